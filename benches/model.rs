//! Speed of the blendshape model at paper scale (`make bench`; figures in docs/performance.md):
//! 972,000 frames of 90 face markers (Li and Deng's 135 minutes at 120 Hz) with gaps that do not
//! repeat (`sample::long_take`), and the same take without gaps, in one run; 10 regions and 3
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

/// The take (with gaps, or without), its layout and model, stabilized.
fn data(gaps: bool) -> &'static (Take, Layout, Model) {
    static DATA: [OnceLock<(Take, Layout, Model)>; 2] = [OnceLock::new(), OnceLock::new()];
    DATA[gaps as usize].get_or_init(|| {
        let layout = orthoblend::sample::generate(1).expect("sample").layout;
        let mut take = if gaps {
            orthoblend::sample::long_take(FRAMES, 1)
        } else {
            orthoblend::sample::long_take_without_gaps(FRAMES, 1)
        }
        .expect("take");
        let markers = layout.resolve(&take).expect("layout").stabilize;
        stabilize::stabilize(&mut take, &markers).expect("stabilize");
        let model = Model::fit(&take, &layout, None).expect("fit");
        (take, layout, model)
    })
}

#[divan::bench(args = [true, false], sample_count = 7, sample_size = 1)]
fn fit_paper_scale(bencher: Bencher, gaps: bool) {
    let (take, layout, _) = data(gaps);
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| Model::fit(take, layout, None).expect("fit"));
}

/// The whole model and the one of the first 80% (analyze's propagation check), from one pass.
#[divan::bench(sample_count = 7, sample_size = 1)]
fn fit_with_holdout_paper_scale(bencher: Bencher) {
    let (take, layout, _) = data(true);
    bencher
        .counter(ItemsCount::new(FRAMES))
        .bench(|| Model::fit_with_holdout(take, layout, FRAMES * 4 / 5).expect("fit"));
}

#[divan::bench(args = [true, false], sample_count = 7, sample_size = 1)]
fn project_paper_scale(bencher: Bencher, gaps: bool) {
    let (take, _, model) = data(gaps);
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| model.project(take).expect("project"));
}

#[divan::bench(args = [Estimator::Projection, Estimator::Conditional], sample_count = 100, sample_size = 100)]
fn propagate_one_frame(bencher: Bencher, estimator: Estimator) {
    let (_, _, model) = data(true);
    let before = vec![0.3; 30];
    let mut after = before.clone();
    after[27] = 2.0;
    let free = vec![false; 10];
    bencher.bench(|| model.propagate(&before, &after, &free, estimator.into(), 1e-9).expect("propagate"));
}
