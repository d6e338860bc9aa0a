//! The verdict on what the arms physically do after the input (`stability.motion`), on the
//! two cases where the old 5 s envelope test was wrong both ways: on the lunar-rover preset
//! with stiff gains (Km 150, Ks 300, the slave's gravity known, 120 s), `tdpa` keeps both arms
//! swinging long after the operator lets go (the old test called it stable; a limit cycle of
//! 0.29 m at 4.0 s until its observers stopped counting the arms' own damping as network
//! energy, issue 30: now at rest) and `wave` creeps in and comes to rest by 240 s (the old
//! test called it not stable).

use common::metrics::motion::MotionClass;
use common::scenario::{link_preset, Scenario};
use common::sim::{simulate, DelayModel};

fn lunar_rover_stiff(law: &str, duration_s: f64) -> common::metrics::motion::Motion {
    let sets = [
        format!("coupling.law=\"{law}\""),
        "master.controller.k=150.0".into(),
        "slave.controller.k=300.0".into(),
        "slave.controller.gravity=\"known\"".into(),
        format!("run.duration_s={duration_s:?}"),
    ];
    let sc = Scenario::from_toml_str(link_preset("lunar-rover").unwrap(), &sets).unwrap();
    let out = simulate(&sc, DelayModel::Sampled).unwrap();
    out.metrics
        .stability
        .motion
        .expect("every run has its motion verdict")
}

#[test]
fn tdpa_on_the_lunar_rover_with_stiff_gains_comes_to_rest() {
    // Before the mend of its observers: `Sustained`, amplitude 0.29 m, period 4.0 s, the RMS
    // speed of the six 16.8 s windows 0.21-0.34 m/s. Now at rest within the first window.
    let m = lunar_rover_stiff("tdpa", 120.0);
    assert_eq!(m.class, MotionClass::AtRest, "{m:?}");
}

#[test]
fn wave_on_the_lunar_rover_with_stiff_gains_settles_and_comes_to_rest() {
    let m = lunar_rover_stiff("wave", 120.0);
    assert_eq!(m.class, MotionClass::Settling, "{m:?}");
    // Measured 0.025 1/s (a half-life of 27 s); the threshold is ln 2 / 120 s = 0.0058.
    let rate = m.decay_rate_1_s.unwrap();
    assert!(rate > 0.015, "{rate}");
    assert_eq!(lunar_rover_stiff("wave", 240.0).class, MotionClass::AtRest);
}
