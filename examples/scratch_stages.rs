use orthoblend::model::Model;
use std::time::Instant;
fn main() {
    let dir = std::path::Path::new("target/bench/paper");
    let t = Instant::now();
    let mut take = orthoblend::mocap::c3d::read(&dir.join("take.c3d")).unwrap().take;
    eprintln!("read {:?}", t.elapsed());
    let layout = orthoblend::layout::Layout::read(&dir.join("layout.toml")).unwrap();
    let t = Instant::now();
    let res = layout.resolve(&take).unwrap();
    let _m = orthoblend::mocap::stabilize::stabilize(&mut take, &res.stabilize).unwrap();
    eprintln!("stabilize {:?}", t.elapsed());
    let t = Instant::now();
    let (model, trained) = Model::fit_with_holdout(&take, &layout, 777_600).unwrap();
    eprintln!("fit {:?}", t.elapsed());
    let t = Instant::now();
    let p = model.project(&take).unwrap();
    eprintln!("project {:?}", t.elapsed());
    let t = Instant::now();
    let _e = model.truncation_error(&take, &p.weights).unwrap();
    eprintln!("truncation {:?}", t.elapsed());
    let t = Instant::now();
    let _c = orthoblend::model::held_out_check(&trained, &take, 777_600, 240).unwrap();
    eprintln!("check {:?}", t.elapsed());
}
