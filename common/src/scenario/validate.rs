//! Validation of the raw schema into the typed configuration: every check names its key.

use super::layer::Layer;
use super::*;
use crate::arm::{ArmParams, Kinematics};
use crate::controller::{ControllerHalf, GravityEstimator};
use crate::delay::DelayProfile;
use crate::operator::Operator;
use crate::{Side, Vec2};

impl Scenario {
    /// Validate raw structs.
    pub fn from_raw(mut raw: RawScenario) -> Result<Scenario, ScenarioError> {
        let run = &raw.run;
        let duration_s = positive("run.duration_s", run.duration_s)?;
        let dt_s = positive("run.dt_s", run.dt_s)?;
        if dt_s > duration_s {
            return Err(invalid(
                "run.dt_s",
                format!("must not exceed run.duration_s = {duration_s}, got {dt_s}"),
            ));
        }
        if dt_s < super::MIN_DT_S {
            return Err(invalid(
                "run.dt_s",
                format!("must be at least {} s, got {dt_s}", super::MIN_DT_S),
            ));
        }
        let steps_f = (duration_s / dt_s).round();
        if steps_f > super::MAX_STEPS as f64 {
            return Err(invalid(
                "run.duration_s",
                format!(
                    "{duration_s} s at run.dt_s = {dt_s} s is {steps_f:.3e} steps, more than the {:.0e} a run may have (memory and files grow with the steps logged)",
                    super::MAX_STEPS as f64
                ),
            ));
        }
        let steps = steps_f as u64;
        let log_every = match run.log_every {
            Some(0) => return Err(invalid("run.log_every", "must be >= 1, got 0")),
            Some(n) => n as u64,
            // A row at least every 10 ms.
            None => ((0.01 / dt_s).floor() as u64).max(1),
        };
        let rows = steps / log_every + 1;
        if rows > super::MAX_LOGGED_ROWS {
            return Err(invalid(
                "run.log_every",
                format!(
                    "{rows} rows would be logged ({steps} steps, one row every {log_every}), more than the {:.0e} a run keeps for its figures: log less often",
                    super::MAX_LOGGED_ROWS as f64
                ),
            ));
        }
        let mut master = side_config(Side::Master, &raw.master)?;
        let mut slave = side_config(Side::Slave, &raw.slave)?;
        super::plant::check_external(&raw, &master.plant, &slave.plant)?;
        let (channel, tm, ts) = channel_and_delays(&raw, dt_s)?;
        // The channel's round trip, jitter included (the bounds (11) uses).
        let round_trip_s = super::round_trip_bound_s(&tm, &ts, &channel);
        let coupling = raw.coupling.validate(round_trip_s)?;
        master.controller.law = coupling;
        slave.controller.law = coupling;
        let operator = operator(&raw.operator)?;
        let hand = super::hand::hand(&raw.operator, &slave, steps)?;
        let environment = environment(&raw.environment, &slave)?;
        let timeout_s = match raw.link.timeout_s {
            Some(t) => positive("link.timeout_s", t)?,
            // Silence longer than the jitter's spread can make (as before: 0.1 s plus the
            // uniform jitter), the wider direction's.
            None => {
                0.1 + [&channel.master_to_slave, &channel.slave_to_master]
                    .iter()
                    .map(|d| {
                        let (lo, hi) = d.jitter_range_s();
                        hi - lo.min(0.0)
                    })
                    .fold(0.0, f64::max)
            }
        };
        let mut ros2 = raw.ros2.as_ref().map(|r| r.validate(dt_s)).transpose()?;
        if ros2.is_none() && (master.plant.robot().is_some() || slave.plant.robot().is_some()) {
            // An arm outside is reached over ROS 2: its program's node is on, as `[ros2]`'s
            // defaults make it.
            ros2 = Some(super::RawRos2::default().validate(dt_s)?);
        }
        let link = LinkConfig {
            timeout_s,
            on_outage: raw.link.on_outage,
        };
        Ok(Scenario {
            name: run.name.clone().unwrap_or_else(|| "scenario".into()),
            duration_s,
            dt_s,
            steps,
            log_every,
            master,
            slave,
            tm,
            ts,
            operator,
            environment,
            channel,
            link,
            coupling,
            hand,
            ros2,
            raw,
        })
    }
}

pub(super) fn finite(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be finite, got {v}")))
    }
}

pub(super) fn positive(key: &str, v: f64) -> Result<f64, ScenarioError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be > 0, got {v}")))
    }
}

pub(super) fn non_negative(key: &str, v: f64) -> Result<f64, ScenarioError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be >= 0, got {v}")))
    }
}

pub(super) fn vec2(key: &str, v: [f64; 2]) -> Result<Vec2, ScenarioError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(Vec2::new(v[0], v[1]))
    } else {
        Err(invalid(key, format!("must be finite, got {v:?}")))
    }
}

fn side_config(side: Side, raw: &RawSide) -> Result<SideConfig, ScenarioError> {
    let p = side.name();
    let arm = ArmParams {
        m1_kg: positive(&format!("{p}.arm.m1_kg"), raw.arm.m1_kg)?,
        m2_kg: positive(&format!("{p}.arm.m2_kg"), raw.arm.m2_kg)?,
        l1_m: positive(&format!("{p}.arm.l1_m"), raw.arm.l1_m)?,
        l2_m: positive(&format!("{p}.arm.l2_m"), raw.arm.l2_m)?,
        g_m_s2: non_negative(&format!("{p}.arm.g_m_s2"), raw.arm.g_m_s2)?,
    };
    let x0_m = vec2(&format!("{p}.x0_m"), raw.x0_m)?;
    let kinematics: Kinematics = arm.kinematics();
    let q0_rad = kinematics
        .inverse(x0_m)
        .map_err(|e| invalid(format!("{p}.x0_m"), format!("{e}, got {:?}", raw.x0_m)))?;
    let c = &raw.controller;
    let k = positive(&format!("{p}.controller.k"), c.k)?;
    let b = positive(&format!("{p}.controller.b"), c.b)?;
    let gamma_key = format!("{p}.controller.gamma");
    let gamma = vec2(&gamma_key, c.gamma)?;
    let a_hat0 = vec2(&format!("{p}.controller.a_hat0"), c.a_hat0)?;
    let adaptive = matches!(
        c.gravity,
        GravityMode::Adaptive | GravityMode::AdaptiveFiltered
    );
    if adaptive && gamma.iter().any(|g| *g <= 0.0) {
        return Err(invalid(
            &gamma_key,
            format!("must be > 0 in every component, got {:?}", c.gamma),
        ));
    }
    let gravity = match c.gravity {
        GravityMode::Known => GravityEstimator::Known {
            a_true: arm.gravity_params(),
        },
        GravityMode::None => GravityEstimator::None,
        GravityMode::Adaptive => GravityEstimator::Adaptive { gamma },
        GravityMode::AdaptiveFiltered => {
            let need = |name: &str| {
                invalid(
                    format!("{p}.controller.{name}"),
                    "required when gravity = \"adaptive-filtered\"",
                )
            };
            let lambda = non_negative(
                &format!("{p}.controller.lambda"),
                c.lambda.ok_or_else(|| need("lambda"))?,
            )?;
            let a_min = vec2(
                &format!("{p}.controller.a_min"),
                c.a_min.ok_or_else(|| need("a_min"))?,
            )?;
            let a_max = vec2(
                &format!("{p}.controller.a_max"),
                c.a_max.ok_or_else(|| need("a_max"))?,
            )?;
            if (0..2).any(|i| a_min[i] > a_max[i]) {
                return Err(invalid(
                    format!("{p}.controller.a_max"),
                    format!(
                        "must be >= a_min = {:?} in every component, got {:?}",
                        c.a_min.unwrap_or_default(),
                        c.a_max.unwrap_or_default()
                    ),
                ));
            }
            GravityEstimator::AdaptiveFiltered {
                gamma,
                lambda,
                a_min,
                a_max,
            }
        }
    };
    let tau_max_nm = match c.tau_max_nm {
        Some(t) => Some(positive(&format!("{p}.controller.tau_max_nm"), t)?),
        None => None,
    };
    Ok(SideConfig {
        side,
        x0_m,
        q0_rad,
        arm,
        controller: ControllerHalf {
            side,
            kinematics,
            k,
            b,
            gravity,
            tau_max_nm,
            law: crate::coupling::CouplingLaw::Paper,
        },
        gravity_mode: c.gravity,
        a_hat0,
        plant: super::plant::plant_source(side, raw.plant, raw.robot.as_ref())?,
    })
}

fn delay_profile(key: &str, raw: &RawDelay, dt_s: f64) -> Result<DelayProfile, ScenarioError> {
    Ok(match *raw {
        RawDelay::Constant { delay_s } => DelayProfile::Constant {
            delay_s: non_negative(&format!("{key}.delay_s"), delay_s)?,
        },
        RawDelay::Sinusoid {
            offset_s,
            amplitude_s,
            omega_rad_s,
            phase_rad,
        } => {
            let offset_s = non_negative(&format!("{key}.offset_s"), offset_s)?;
            let amplitude_s = finite(&format!("{key}.amplitude_s"), amplitude_s)?;
            if amplitude_s.abs() > offset_s {
                return Err(invalid(
                    format!("{key}.amplitude_s"),
                    format!("|amplitude_s| must not exceed offset_s = {offset_s} (a delay is never negative), got {amplitude_s}"),
                ));
            }
            DelayProfile::Sinusoid {
                offset_s,
                amplitude_s,
                omega_rad_s: finite(&format!("{key}.omega_rad_s"), omega_rad_s)?,
                phase_rad: finite(&format!("{key}.phase_rad"), phase_rad)?,
            }
        }
        RawDelay::Trace { ref points } => {
            let pkey = format!("{key}.points");
            if points.is_empty() {
                return Err(invalid(&pkey, "needs at least one [t_s, delay_s] point"));
            }
            let mut out = Vec::with_capacity(points.len());
            for (i, p) in points.iter().enumerate() {
                let t = finite(&format!("{pkey}[{i}][0]"), p[0])?;
                let d = non_negative(&format!("{pkey}[{i}][1]"), p[1])?;
                if let Some(&(prev, _)) = out.last() {
                    if t <= prev {
                        return Err(invalid(
                            format!("{pkey}[{i}][0]"),
                            format!("times must increase strictly, got {t} after {prev}"),
                        ));
                    }
                }
                out.push((t, d));
            }
            DelayProfile::Trace { points: out }
        }
        RawDelay::PacketTrace {
            ref delays_s,
            ref lost,
        } => {
            let dkey = format!("{key}.delays_s");
            if delays_s.is_empty() {
                return Err(invalid(&dkey, "needs at least one delay"));
            }
            for (i, d) in delays_s.iter().enumerate() {
                non_negative(&format!("{dkey}[{i}]"), *d)?;
            }
            let mut flags = vec![false; if lost.is_empty() { 0 } else { delays_s.len() }];
            for (i, &l) in lost.iter().enumerate() {
                let slot = flags.get_mut(l as usize).ok_or_else(|| {
                    invalid(
                        format!("{key}.lost[{i}]"),
                        format!("sample {l} is beyond the trace's {} delays", delays_s.len()),
                    )
                })?;
                *slot = true;
            }
            DelayProfile::PerPacket {
                delays_s: delays_s.clone().into(),
                lost: flags.into(),
                dt_s,
            }
        }
        RawDelay::TraceFile { ref file, .. } => {
            return Err(invalid(
                format!("{key}.file"),
                format!("{file:?} was not read: trace files are read by the program that loads the scenario (relative to the scenario file)"),
            ))
        }
    })
}

fn operator(raw: &RawOperator) -> Result<Operator, ScenarioError> {
    let window = |active_s: f64, ramp_s: f64| -> Result<(f64, f64), ScenarioError> {
        let active_s = non_negative("operator.active_s", active_s)?;
        let ramp_s = non_negative("operator.ramp_s", ramp_s)?;
        if 2.0 * ramp_s > active_s {
            return Err(invalid(
                "operator.ramp_s",
                format!("two ramps must fit in operator.active_s = {active_s}, got {ramp_s}"),
            ));
        }
        Ok((active_s, ramp_s))
    };
    Ok(match *raw {
        RawOperator::None => Operator::None,
        RawOperator::Rotating {
            amplitude_n,
            omega_rad_s,
            active_s,
            ramp_s,
        } => {
            let (active_s, ramp_s) = window(active_s, ramp_s)?;
            Operator::Rotating {
                amplitude_n: finite("operator.amplitude_n", amplitude_n)?,
                omega_rad_s: finite("operator.omega_rad_s", omega_rad_s)?,
                active_s,
                ramp_s,
            }
        }
        RawOperator::Constant {
            force_n,
            active_s,
            ramp_s,
        } => {
            let (active_s, ramp_s) = window(active_s, ramp_s)?;
            Operator::Constant {
                force_n: vec2("operator.force_n", force_n)?,
                active_s,
                ramp_s,
            }
        }
        RawOperator::Impedance {
            center_m,
            radius_m,
            omega_rad_s,
            stiffness_n_m,
            damping_n_s_m,
        } => Operator::Impedance {
            center_m: vec2("operator.center_m", center_m)?,
            radius_m: non_negative("operator.radius_m", radius_m)?,
            omega_rad_s: finite("operator.omega_rad_s", omega_rad_s)?,
            stiffness_n_m: non_negative("operator.stiffness_n_m", stiffness_n_m)?,
            damping_n_s_m: non_negative("operator.damping_n_s_m", damping_n_s_m)?,
        },
        // A person's hand: the impedance hand, its target still until something moves it.
        RawOperator::Live {
            start_m,
            stiffness_n_m,
            damping_n_s_m,
            ..
        }
        | RawOperator::Recorded {
            start_m,
            stiffness_n_m,
            damping_n_s_m,
            ..
        } => Operator::Impedance {
            center_m: vec2("operator.start_m", start_m)?,
            radius_m: 0.0,
            omega_rad_s: 0.0,
            stiffness_n_m: non_negative("operator.stiffness_n_m", stiffness_n_m)?,
            damping_n_s_m: non_negative("operator.damping_n_s_m", damping_n_s_m)?,
        },
    })
}

/// The channel of both directions and their delay profiles: `[delay.<direction>]`, or a
/// netem line's `delay`, exactly one of the two.
fn channel_and_delays(
    raw: &RawScenario,
    dt_s: f64,
) -> Result<(ChannelConfig, DelayProfile, DelayProfile), ScenarioError> {
    let top = Layer::of(&raw.channel, "channel")?;
    let mut dirs = Vec::new();
    for (name, over, delay) in [
        (
            "master_to_slave",
            &raw.channel.master_to_slave,
            &raw.delay.master_to_slave,
        ),
        (
            "slave_to_master",
            &raw.channel.slave_to_master,
            &raw.delay.slave_to_master,
        ),
    ] {
        let prefix = format!("channel.{name}");
        let layer = match over {
            Some(o) => {
                if !o.outage.is_empty() {
                    return Err(invalid(
                        format!("{prefix}.outage"),
                        "outages are scheduled in [channel] (each has its own direction)",
                    ));
                }
                if o.master_to_slave.is_some() || o.slave_to_master.is_some() {
                    return Err(invalid(
                        &prefix,
                        "a direction's table cannot hold another direction",
                    ));
                }
                Layer::of(o, &prefix)?.over(&top)
            }
            None => top.clone(),
        };
        let dkey = format!("delay.{name}");
        let profile = match (delay, &layer.delay_s) {
            (Some(_), Some((_, nkey))) => {
                return Err(invalid(
                    &dkey,
                    format!("this direction's delay is also given by {nkey}: give it once"),
                ))
            }
            (Some(d), None) => delay_profile(&dkey, d, dt_s)?,
            (None, Some((d, _))) => DelayProfile::Constant { delay_s: *d },
            (None, None) => {
                return Err(invalid(
                    &dkey,
                    "missing: give [delay.<direction>] or a netem line with `delay`",
                ))
            }
        };
        dirs.push((layer.validate()?, profile));
    }
    let mut outages = Vec::with_capacity(raw.channel.outage.len());
    for (i, o) in raw.channel.outage.iter().enumerate() {
        let start_s = non_negative(&format!("channel.outage[{i}].start_s"), o.start_s)?;
        let duration_s = positive(&format!("channel.outage[{i}].duration_s"), o.duration_s)?;
        outages.push(Outage {
            from: match o.direction {
                OutageDirection::MasterToSlave => Some(Side::Master),
                OutageDirection::SlaveToMaster => Some(Side::Slave),
                OutageDirection::Both => None,
            },
            start_s,
            end_s: start_s + duration_s,
        });
    }
    let (s2m, ts) = dirs.pop().expect("two directions");
    let (m2s, tm) = dirs.pop().expect("two directions");
    Ok((
        ChannelConfig {
            master_to_slave: m2s,
            slave_to_master: s2m,
            outages,
        },
        tm,
        ts,
    ))
}

fn environment(raw: &RawEnvironment, slave: &SideConfig) -> Result<Environment, ScenarioError> {
    use crate::environment::{ContactLaw, Wall};
    let mut walls = Vec::with_capacity(raw.wall.len());
    for (i, w) in raw.wall.iter().enumerate() {
        let key = |k: &str| format!("environment.wall[{i}].{k}");
        let point_m = vec2(&key("point_m"), w.point_m)?;
        let n = vec2(&key("normal"), w.normal)?;
        let len = n.norm();
        if !(len.is_finite() && len > 1e-12) {
            return Err(invalid(
                key("normal"),
                format!("must be a non-zero vector, got {:?}", w.normal),
            ));
        }
        let normal = n / len;
        let stiffness = positive(&key("stiffness_n_m"), w.stiffness_n_m)?;
        let only_hc = |k: &str, given: bool| -> Result<(), ScenarioError> {
            if given {
                Err(invalid(key(k), "only for law = \"hunt-crossley\""))
            } else {
                Ok(())
            }
        };
        let law = match w.law {
            ContactLawName::KelvinVoigt => {
                only_hc("exponent", w.exponent.is_some())?;
                only_hc("alpha_s_m", w.alpha_s_m.is_some())?;
                ContactLaw::KelvinVoigt {
                    stiffness_n_m: stiffness,
                    damping_n_s_m: non_negative(
                        &key("damping_n_s_m"),
                        w.damping_n_s_m.unwrap_or(0.0),
                    )?,
                }
            }
            ContactLawName::HuntCrossley => {
                if w.damping_n_s_m.is_some() {
                    return Err(invalid(
                        key("damping_n_s_m"),
                        "not for law = \"hunt-crossley\": its damping is alpha_s_m",
                    ));
                }
                ContactLaw::HuntCrossley {
                    stiffness,
                    exponent: positive(&key("exponent"), w.exponent.unwrap_or(1.5))?,
                    alpha_s_m: non_negative(&key("alpha_s_m"), w.alpha_s_m.unwrap_or(0.0))?,
                }
            }
        };
        let wall = Wall {
            point_m,
            normal,
            law,
        };
        let d = wall.penetration_m(slave.x0_m);
        if d > 0.0 {
            return Err(invalid(
                key("point_m"),
                format!(
                    "the slave starts inside this wall ({d:.4} m deep at slave.x0_m = [{}, {}])",
                    slave.x0_m[0], slave.x0_m[1]
                ),
            ));
        }
        walls.push(wall);
    }
    let mut pushes = Vec::with_capacity(raw.push.len());
    for (i, p) in raw.push.iter().enumerate() {
        let key = |k: &str| format!("environment.push[{i}].{k}");
        let duration_s = positive(&key("duration_s"), p.duration_s)?;
        let ramp_s = non_negative(&key("ramp_s"), p.ramp_s)?;
        if 2.0 * ramp_s > duration_s {
            return Err(invalid(
                key("ramp_s"),
                format!("two ramps must fit in duration_s = {duration_s}, got {ramp_s}"),
            ));
        }
        pushes.push(crate::environment::Push {
            force_n: vec2(&key("force_n"), p.force_n)?,
            start_s: non_negative(&key("start_s"), p.start_s)?,
            duration_s,
            ramp_s,
        });
    }
    Ok(Environment::with_pushes(walls, pushes))
}
