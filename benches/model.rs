//! Speed of the blendshape model at paper scale (`make bench`; figures in docs/performance.md):
//! 972,000 frames of 90 face markers (Li and Deng's 135 minutes at 120 Hz), 10 regions and 3
//! hierarchy nodes.

use divan::counter::ItemsCount;
use divan::Bencher;
use orthoblend::layout::Layout;
use orthoblend::mocap::{stabilize, Take};
use orthoblend::model::{Estimator, Model};
use std::sync::OnceLock;

const FRAMES: usize = 972_000;

fn main() {
    divan::main();
}

fn data() -> &'static (Take, Layout, Model) {
    static DATA: OnceLock<(Take, Layout, Model)> = OnceLock::new();
    DATA.get_or_init(|| {
        let layout = orthoblend::sample::generate(1).expect("sample").layout;
        let mut take = orthoblend::sample::long_take(FRAMES, 1).expect("take");
        let markers = layout.resolve(&take).expect("layout").stabilize;
        stabilize::stabilize(&mut take, &markers).expect("stabilize");
        let model = Model::fit(&take, &layout, None).expect("fit");
        (take, layout, model)
    })
}

#[divan::bench(sample_count = 7, sample_size = 1)]
fn fit_paper_scale(bencher: Bencher) {
    let (take, layout, _) = data();
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| Model::fit(take, layout, None).expect("fit"));
}

#[divan::bench(sample_count = 7, sample_size = 1)]
fn project_paper_scale(bencher: Bencher) {
    let (take, _, model) = data();
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| model.project(take).expect("project"));
}

#[divan::bench(args = [Estimator::Projection, Estimator::Conditional], sample_count = 100, sample_size = 100)]
fn propagate_one_frame(bencher: Bencher, estimator: Estimator) {
    let (_, _, model) = data();
    let before = vec![0.3; 30];
    let mut after = before.clone();
    after[27] = 2.0;
    let free = vec![false; 10];
    bencher.bench(|| model.propagate(&before, &after, &free, estimator, 1e-9).expect("propagate"));
}
