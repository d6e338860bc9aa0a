//! Runs the paper scenario repeatedly, for profiling the simulator (`perf record`).
fn main() {
    let sc = common::scenario::Scenario::paper();
    let model = match std::env::args().nth(1).as_deref() {
        Some("sampled") => common::sim::DelayModel::Sampled,
        _ => common::sim::DelayModel::Continuous,
    };
    for _ in 0..100 {
        std::hint::black_box(common::sim::simulate(&sc, model).expect("finite"));
    }
}
