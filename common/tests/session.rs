//! A person's first session (`scenarios/session.toml`, what `teleop run --operator ...` runs
//! without a scenario) looks like teleoperation: on every built-in link the slave follows a
//! recorded hand to where it stops, and the run is stable. The paper's setup under the same
//! hand does not (its slave hangs below the master), so the test can tell the two apart.

use common::compare::{Gains, Link, LAB_LINK};
use common::scenario::{link_preset, Scenario, LINK_PRESETS, PAPER_TOML, SESSION_TOML};
use common::sim::{simulate, DelayModel};

/// A hand that moves the target to four corners of a 10-20 cm box, 3 s apart, then back to
/// the start, and holds there for the rest of the run.
const HAND: &str = "operator={kind=\"recorded\", start_m=[0.55, 0.45], stiffness_n_m=200.0, \
    damping_n_s_m=40.0, targets=[[3000.0, 0.55, 0.55], [6000.0, 0.65, 0.55], \
    [9000.0, 0.65, 0.40], [12000.0, 0.50, 0.40], [15000.0, 0.55, 0.45]]}";

fn links() -> Vec<Link> {
    let mut links = vec![Link::lab()];
    for (name, _) in LINK_PRESETS {
        let text = link_preset(name).expect("a built-in preset");
        links.push(Link::from_toml(name, text).expect("a valid preset"));
    }
    assert_eq!(links[0].name, LAB_LINK);
    links
}

fn on(link: &Link, base: &str, sets: &[&str]) -> Scenario {
    let base_sc = Scenario::from_toml_str(base, &[]).expect("a valid built-in scenario");
    let mut all: Vec<String> = vec![HAND.into(), "run.duration_s=40.0".into()];
    all.extend(sets.iter().map(|s| s.to_string()));
    link.scenario(
        base,
        base_sc.raw.coupling.law,
        base_sc.channel.master_to_slave.seed,
        Gains::of(&base_sc),
        &all,
    )
    .unwrap_or_else(|e| panic!("{}: {e}", link.name))
}

#[test]
fn the_slave_follows_the_hand_on_every_built_in_link() {
    for link in links() {
        let sc = on(&link, SESSION_TOML, &[]);
        let out = simulate(&sc, DelayModel::Sampled).expect("the session runs");
        let m = &out.metrics;
        assert!(
            m.stability.empirical.stable,
            "{}: {:?}",
            link.name, m.stability.empirical
        );
        // 25 s after the hand stopped the slave is where the master is: measured 0.0-0.1 mm
        // RMS over the last 5 s on every preset (ets-vii and lunar-rover 0.1 mm); 1 mm is ten
        // times that, and 70 times below the paper's setup's 70 mm.
        assert!(
            m.tracking.rms_last5s_m < 1e-3,
            "{}: the slave is {:.1} mm from the master at rest",
            link.name,
            m.tracking.rms_last5s_m * 1e3
        );
        // While the hand moves the error is the delay's lag: 20-73 mm RMS over the run,
        // growing with the round trip (measured); 100 mm would be a slave left behind.
        assert!(
            m.tracking.rms_m < 0.1,
            "{}: {:.1} mm RMS over the session",
            link.name,
            m.tracking.rms_m * 1e3
        );
        // It learned the gravity it was not told: a = [g m2 l2, g l1 (m1 + m2)] = [10, 30].
        let a = m.estimates.slave_a_hat_final;
        assert!(
            (a[0] - 10.0).abs() < 1.0 && (a[1] - 30.0).abs() < 1.0,
            "{}: a_hat {a:?}",
            link.name
        );
    }
}

#[test]
fn the_papers_setup_under_the_same_hand_leaves_the_slave_hanging() {
    // The paper's arms start apart; start them at the hand as the session does.
    let link = Link::from_toml("iss-tdrss", link_preset("iss-tdrss").unwrap()).unwrap();
    let sc = on(
        &link,
        PAPER_TOML,
        &["master.x0_m=[0.55, 0.45]", "slave.x0_m=[0.55, 0.45]"],
    );
    let out = simulate(&sc, DelayModel::Sampled).expect("the paper's setup runs");
    assert!(
        out.metrics.tracking.rms_last5s_m > 0.03,
        "{:.1} mm",
        out.metrics.tracking.rms_last5s_m * 1e3
    );
}
