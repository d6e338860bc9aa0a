//! The wire format's tests: round trips, every kind of garbage with its reason, and
//! properties over arbitrary bytes.

use super::*;
use proptest::prelude::*;

fn sample() -> StateMsg {
    StateMsg {
        session: "s1".into(),
        seq: 42,
        t_send_s: 0.042,
        send_unix_ns: 1_700_000_000_000_000_000,
        x_m: [0.78, 0.85],
        xd_m_s: [-0.1, 0.2],
        wave: [1.5, -0.5],
        energy_in_j: 0.25,
    }
}

fn body(m: &impl Serialize) -> Vec<u8> {
    bincode::serde::encode_to_vec(m, config()).unwrap()
}

#[test]
fn round_trip() {
    let m = sample();
    assert_eq!(decode::<StateMsg>(&encode(&m)), Ok(m.clone()));
    let d = DeliveryMsg {
        state: m,
        due_s: 0.5,
    };
    assert_eq!(decode_relayed(&encode(&d)), Ok(Relayed::Delivery(d)));
    let g = GrantMsg {
        session: "s1".into(),
        ticks: 77,
    };
    assert_eq!(decode_relayed(&encode(&g)), Ok(Relayed::Grant(g)));
}

#[test]
fn rejects_each_kind_of_garbage_with_its_reason() {
    let good = encode(&sample());
    assert_eq!(decode::<StateMsg>(&[]), Err(DecodeError::Empty));
    let mut v = good.clone();
    v[0] = 9;
    // A damaged header is damage, not another version.
    assert_eq!(decode::<StateMsg>(&v), Err(DecodeError::Checksum));
    let b = body(&sample());
    assert_eq!(
        decode::<StateMsg>(&seal_as(9, StateMsg::KIND, &b)),
        Err(DecodeError::Version(9))
    );
    assert_eq!(decode::<StartMsg>(&good), Err(DecodeError::Kind(1, 2)));
    assert_eq!(
        decode::<StateMsg>(&good[..good.len() - 3]),
        Err(DecodeError::Checksum)
    );
    assert_eq!(decode::<StateMsg>(&good[..6]), Err(DecodeError::Checksum));
    assert_eq!(decode::<StateMsg>(&good[..3]), Err(DecodeError::Malformed));
    assert_eq!(
        decode::<StateMsg>(&seal(StateMsg::KIND, &b[..b.len() - 3])),
        Err(DecodeError::Malformed)
    );
    let mut long = b.clone();
    long.push(0);
    assert_eq!(
        decode::<StateMsg>(&seal(StateMsg::KIND, &long)),
        Err(DecodeError::TrailingBytes(1))
    );
    for bad in [f64::NAN, f64::INFINITY, 1e9] {
        let mut m = sample();
        m.x_m[1] = bad;
        assert_eq!(
            decode::<StateMsg>(&encode(&m)),
            Err(DecodeError::BadValue("x_m"))
        );
        let mut m = sample();
        m.xd_m_s[0] = bad;
        assert_eq!(
            decode::<StateMsg>(&encode(&m)),
            Err(DecodeError::BadValue("xd_m_s"))
        );
    }
    for bad in [f64::NAN, f64::INFINITY, 1e9] {
        let mut m = sample();
        m.wave[1] = bad;
        assert_eq!(
            decode::<StateMsg>(&encode(&m)),
            Err(DecodeError::BadValue("wave"))
        );
    }
    for bad in [f64::NAN, -1.0, 1e12] {
        let mut m = sample();
        m.energy_in_j = bad;
        assert_eq!(
            decode::<StateMsg>(&encode(&m)),
            Err(DecodeError::BadValue("energy_in_j"))
        );
    }
    let mut m = sample();
    m.t_send_s = -1.0;
    assert_eq!(
        decode::<StateMsg>(&encode(&m)),
        Err(DecodeError::BadValue("t_send_s"))
    );
    // A delivery due before it was sent, or never.
    for due_s in [0.0, f64::NAN] {
        let d = DeliveryMsg {
            state: sample(),
            due_s,
        };
        assert_eq!(
            decode::<DeliveryMsg>(&encode(&d)),
            Err(DecodeError::BadValue("due_s"))
        );
    }
}

#[test]
fn a_push_is_an_operator_input_of_its_own_and_the_older_ones_keep_their_tags() {
    let msg = |input| OperatorMsg {
        session: "s".into(),
        seq: 1,
        send_unix_ns: 2,
        input,
    };
    // The tag is the variant's index: the inputs from before `Push` encode as they did.
    assert_eq!(body(&OperatorInput::Recenter), vec![3]);
    assert_eq!(body(&OperatorInput::Push([1.0, 2.0]))[0], 4);
    let m = msg(OperatorInput::Push([12.5, -3.0]));
    assert_eq!(decode::<OperatorMsg>(&encode(&m)), Ok(m));
    for bad in [[f64::NAN, 0.0], [MAX_OPERATOR_FORCE_N * 1.01, 0.0]] {
        assert_eq!(
            msg(OperatorInput::Push(bad)).validate(),
            Err(DecodeError::BadValue("operator input"))
        );
    }
}

#[test]
fn a_sample_is_checked_against_its_session_and_tick() {
    let m = sample();
    assert_eq!(m.check("s1", 0.001, 1.0), Ok(()));
    assert_eq!(m.check("s2", 0.001, 1.0), Err(SampleError::Session));
    assert_eq!(m.check("s1", 0.002, 1.0), Err(SampleError::Time));
    assert_eq!(m.check("s1", 0.001, 0.04), Err(SampleError::Time));
}

/// What an accepted state must satisfy, stated independently of `validate`.
fn in_range(m: &StateMsg) -> bool {
    let ok = |v: &f64| v.is_finite() && v.abs() <= MAX_ABS_VALUE;
    m.t_send_s.is_finite()
        && m.t_send_s >= 0.0
        && m.x_m.iter().all(ok)
        && m.xd_m_s.iter().all(ok)
        && m.wave
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_ABS_WAVE)
        && m.energy_in_j.is_finite()
        && (0.0..=MAX_ENERGY_J).contains(&m.energy_in_j)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100_000))]

    /// Whatever the bytes, decoding returns a value or an error, never a panic.
    #[test]
    fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..160)) {
        let _ = decode::<StateMsg>(&bytes);
        let _ = decode::<StartMsg>(&bytes);
        let _ = decode_relayed(&bytes);
    }

    /// Arbitrary bodies behind a valid header and checksum exercise the body decoder: it
    /// never panics, and whatever it accepts is finite and in range.
    #[test]
    fn accepted_bodies_are_in_range(body in proptest::collection::vec(any::<u8>(), 0..160)) {
        if let Ok(m) = decode::<StateMsg>(&seal(StateMsg::KIND, &body)) {
            prop_assert!(in_range(&m), "{m:?}");
        }
        if let Ok(d) = decode::<DeliveryMsg>(&seal(DeliveryMsg::KIND, &body)) {
            prop_assert!(in_range(&d.state) && d.due_s.is_finite() && d.due_s >= d.state.t_send_s, "{d:?}");
        }
    }

    /// Any valid message survives the round trip bit for bit.
    #[test]
    fn valid_messages_round_trip(seq in any::<u64>(), t in 0.0f64..1e6, x in -1e3f64..1e3, v in -1e3f64..1e3, lead in 0.0f64..10.0) {
        let state = StateMsg { session: "s".into(), seq, t_send_s: t, send_unix_ns: seq, x_m: [x, -x], xd_m_s: [v, -v], wave: [v, x], energy_in_j: x.abs() };
        let d = DeliveryMsg { state, due_s: t + lead };
        prop_assert_eq!(decode::<DeliveryMsg>(&encode(&d)), Ok(d));
    }

    /// The hand-written body of a sample is bincode's, byte for byte, across every width of
    /// its variable-length integers.
    #[test]
    fn a_samples_body_is_bincodes(session in "[a-z0-9-]{0,300}", seq in any::<u64>(), small in 0u64..70_000, send in any::<u64>(), f in proptest::array::uniform8(any::<f64>())) {
        for (seq, send) in [(seq, send), (small, small), (small << 16, send >> 20)] {
            let m = StateMsg { session: session.clone(), seq, t_send_s: f[7], send_unix_ns: send, x_m: [f[0], f[1]], xd_m_s: [f[2], f[3]], wave: [f[4], f[5]], energy_in_j: f[6] };
            let mut ours = Vec::new();
            m.write_body(&mut ours);
            prop_assert_eq!(ours, body(&m));
            prop_assert_eq!(encode(&m), seal(StateMsg::KIND, &body(&m)));
        }
    }

    /// The hand-written readers accept what bincode accepts, and read the same values, on
    /// arbitrary bodies and on damaged real ones (a byte changed, cut short, or extended).
    #[test]
    fn the_samples_readers_are_bincodes(junk in proptest::collection::vec(any::<u8>(), 0..120), at in any::<usize>(), byte in any::<u8>(), cut in 0usize..120) {
        let real = body(&DeliveryMsg { state: sample(), due_s: 1.0 });
        let mut changed = real.clone();
        let i = at % changed.len();
        changed[i] = byte;
        let mut longer = real.clone();
        longer.extend_from_slice(&junk);
        for b in [junk.clone(), changed, real[..cut.min(real.len())].to_vec(), longer, real.clone()] {
            let theirs: Option<(StateMsg, usize)> = bincode::serde::decode_from_slice(&b, config()).ok();
            prop_assert_eq!(format!("{:?}", StateMsg::read_body(&b)), format!("{theirs:?}"));
            let theirs: Option<(DeliveryMsg, usize)> = bincode::serde::decode_from_slice(&b, config()).ok();
            prop_assert_eq!(format!("{:?}", DeliveryMsg::read_body(&b)), format!("{theirs:?}"));
        }
    }

    /// The relay's forwarded frame is the delivery's own encoding, byte for byte.
    #[test]
    fn a_forwarded_sample_is_the_deliverys_encoding(session in "[a-z0-9-]{0,40}", seq in any::<u64>(), send in any::<u64>(), f in proptest::array::uniform8(any::<f64>()), t in any::<f64>(), due in any::<f64>()) {
        let state = StateMsg { session, seq, t_send_s: t, send_unix_ns: send, x_m: [f[0], f[1]], xd_m_s: [f[2], f[3]], wave: [f[4], f[5]], energy_in_j: f[6] };
        let frame = encode(&state);
        prop_assert_eq!(delivery_frame(&frame, due), encode(&DeliveryMsg { state, due_s: due }));
    }

    /// Flipping any one bit of a valid frame is always caught: a corrupted sample never
    /// reaches an arm (CRC-32 detects every error burst of up to 32 bits).
    #[test]
    fn flipping_a_bit_is_always_caught(i in 0usize..400, bit in 0u8..8) {
        let v = encode(&DeliveryMsg { state: sample(), due_s: 1.0 });
        let mut w = v.clone();
        let i = i % v.len();
        w[i] ^= 1 << bit;
        prop_assert!(decode_relayed(&w).is_err());
    }
}
