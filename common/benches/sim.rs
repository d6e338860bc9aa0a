//! One paper run (20 s at 1 ms: 20 000 RK4 steps of both arms) per iteration, in both delay
//! models. Target: under 5 ms per run.

use common::scenario::Scenario;
use common::sim::{simulate, DelayModel};
use criterion::{criterion_group, criterion_main, Criterion};

fn paper_run(c: &mut Criterion) {
    let sc = Scenario::paper();
    let mut g = c.benchmark_group("paper_run_20s");
    for model in [DelayModel::Continuous, DelayModel::Sampled] {
        g.bench_function(model.name(), |b| {
            b.iter(|| simulate(std::hint::black_box(&sc), model).expect("finite"))
        });
    }
    g.finish();
}

criterion_group!(benches, paper_run);
criterion_main!(benches);
