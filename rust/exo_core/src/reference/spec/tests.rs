//! Tests of the reference specifications.

use super::*;
use crate::reference::Gait;

fn map(pairs: &[(&str, Value)]) -> Value {
    Value::Map(
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect(),
    )
}

#[test]
fn names_give_the_presets() {
    for (name, preset) in [("knee", Reference::knee()), ("sweep", Reference::sweep())] {
        let spec = ReferenceSpec::from_value("reference", &Value::Str(name.into())).unwrap();
        assert_eq!(spec, ReferenceSpec::Fixed(preset));
        assert_eq!(spec.to_value(), Value::Str(name.into()));
    }
}

#[test]
fn a_longer_gait_period_stretches_the_preset() {
    let spec = ReferenceSpec::from_value(
        "reference",
        &map(&[
            ("name", Value::Str("knee".into())),
            ("period", Value::Float(2.3)),
        ]),
    )
    .unwrap();
    let ReferenceSpec::Fixed(Reference::Gait(g)) = spec else {
        panic!("a gait")
    };
    let Reference::Gait(knee) = Reference::knee() else {
        panic!("a gait")
    };
    assert_eq!(g.period, 2.3);
    assert_eq!(g.peaks[0].center, knee.peaks[0].center * 2.0);
}

#[test]
fn random_gaits_differ_per_draw_and_stay_within_their_ranges() {
    let spec = ReferenceSpec::from_value("reference", &Value::Str("random_gait".into())).unwrap();
    assert_eq!(spec.to_value(), Value::Str("random_gait".into()));
    assert_eq!(spec.period(), None);
    let d = RandomGait::default();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut counts = [0usize; 4];
    let mut periods = Vec::new();
    for _ in 0..400 {
        let Reference::Gait(g) = spec.instantiate(&mut rng).unwrap() else {
            panic!("a gait")
        };
        assert!((d.period.0..=d.period.1).contains(&g.period));
        assert!((1..=d.peaks).contains(&g.peaks.len()));
        counts[g.peaks.len()] += 1;
        periods.push(g.period);
        for p in &g.peaks {
            assert!((0.0..g.period).contains(&p.center));
            assert!(p.width >= d.width.0 && p.width <= d.width.1.min(g.period / 12.0));
            assert!(p.amplitude <= d.amplitude.1);
        }
        // Overlapping peaks are scaled so that the profile stays within the height range.
        let top = (0..20_000)
            .map(|i| Reference::Gait(g.clone()).value(i as f64 * g.period / 20_000.0))
            .fold(f64::MIN, f64::max);
        assert!(
            top - d.base <= d.amplitude.1 * (1.0 + 1e-3),
            "rise {}",
            top - d.base
        );
    }
    // Every peak count is drawn, and the periods spread over their range.
    assert!(counts[1..].iter().all(|&c| c > 80), "{counts:?}");
    let (lo, hi) = periods
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &p| (a.min(p), b.max(p)));
    assert!(lo < d.period.0 + 0.02 && hi > d.period.1 - 0.02);
}

#[test]
fn random_gait_ranges_are_checked_by_name() {
    let err = |pairs: &[(&str, Value)]| {
        let mut all = vec![("name", Value::Str("random_gait".into()))];
        all.extend_from_slice(pairs);
        ReferenceSpec::from_value("reference", &map(&all))
            .unwrap_err()
            .to_string()
    };
    assert!(err(&[("peaks", Value::Int(0))]).contains("reference['peaks']"));
    assert!(err(&[("period_low", Value::Float(2.0))]).contains("reference['period_high']"));
    assert!(err(&[("width_low", Value::Float(0.2))]).contains("reference['width_high']"));
    assert!(err(&[
        ("width_low", Value::Float(0.09)),
        ("width_high", Value::Float(0.2))
    ])
    .contains("reference['width_low']"));
    assert!(err(&[("amplitude_high", Value::Float(-1.0))]).contains("reference['amplitude_high']"));
    assert!(err(&[("speed", Value::Int(1))]).contains("unknown reference key `speed`"));
}

#[test]
fn bad_options_are_named() {
    let err = |v: Value| {
        ReferenceSpec::from_value("reference", &v)
            .unwrap_err()
            .to_string()
    };
    assert_eq!(
        err(map(&[
            ("name", Value::Str("knee".into())),
            ("speed", Value::Int(1))
        ])),
        "unknown reference key `speed`; allowed: period, base, scale, peaks"
    );
    assert!(err(Value::Str("walk".into())).starts_with("unknown reference `walk`; allowed: knee"));
    assert_eq!(
        err(map(&[
            ("name", Value::Str("constant".into())),
            ("value", Value::Float(2e4))
        ])),
        "reference['value'] = 20000 is out of range: allowed -10000 <= reference['value'] <= 10000"
    );
    assert!(err(map(&[("name", Value::Str("gait".into()))])).contains("needs `peaks`"));
    assert!(err(map(&[("name", Value::Str("table".into()))])).contains("needs `times`"));
    assert!(err(Value::Int(3)).contains("got int"));
}

#[test]
fn a_mixture_draws_each_of_its_profiles_and_names_a_bad_one() {
    let spec = ReferenceSpec::from_value(
        "reference",
        &map(&[
            ("name", Value::Str("mixture".into())),
            (
                "of",
                Value::List(vec![
                    Value::Str("knee".into()),
                    map(&[
                        ("name", Value::Str("multisine".into())),
                        ("amplitude", Value::Float(10.0)),
                    ]),
                ]),
            ),
        ]),
    )
    .unwrap();
    assert_eq!(spec.period(), None);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut counts = [0usize; 2];
    for _ in 0..200 {
        match spec.instantiate(&mut rng).unwrap() {
            r if r == Reference::knee() => counts[0] += 1,
            Reference::Multisine(_) => counts[1] += 1,
            other => panic!("not one of the mixture's profiles: {other:?}"),
        }
    }
    assert!(counts.iter().all(|&c| c > 70), "{counts:?}");
    // The same generator gives the same draws.
    let draw = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..5)
            .map(|_| spec.instantiate(&mut rng).unwrap().value(0.3))
            .collect::<Vec<_>>()
    };
    assert_eq!(draw(4), draw(4));
    let err = |v: Value| {
        ReferenceSpec::from_value("reference", &v)
            .unwrap_err()
            .to_string()
    };
    let mixture = |of: Value| map(&[("name", Value::Str("mixture".into())), ("of", of)]);
    assert!(err(mixture(Value::List(vec![]))).contains("needs at least one profile"));
    assert!(err(mixture(Value::Int(2))).contains("reference['of']"));
    assert!(err(mixture(Value::List(vec![
        Value::Str("knee".into()),
        map(&[
            ("name", Value::Str("constant".into())),
            ("value", Value::Float(2e4))
        ]),
    ])))
    .contains("reference['value'] = 20000 is out of range"));
    assert!(err(map(&[("name", Value::Str("mixture".into()))])).contains("needs `of`"));
}

#[test]
fn the_lowest_value_of_a_gait_is_found_between_overlapping_dips() {
    // Two dips closer than their widths meet between their centers, lower than either.
    let g = Gait {
        period: 1.2,
        base: 12.0,
        peaks: vec![
            Peak {
                center: 0.50,
                width: 0.03,
                amplitude: -8.0,
            },
            Peak {
                center: 0.56,
                width: 0.05,
                amplitude: -6.0,
            },
            Peak {
                center: 0.9,
                width: 0.04,
                amplitude: 30.0,
            },
        ],
    };
    let fine = (0..1_200_000)
        .map(|k| g.value(k as f64 * 1e-6))
        .fold(f64::INFINITY, f64::min);
    let (t, lowest) = g.lowest_dip().unwrap();
    assert!((lowest - fine).abs() < 1e-9, "{lowest} against {fine}");
    assert!((0.50..0.56).contains(&t) && lowest < 12.0 - 8.0);
    // A dip across the wrap of the cycle, reported within the cycle.
    let wrapped = Gait {
        period: 1.0,
        base: 3.0,
        peaks: vec![Peak {
            center: 0.99,
            width: 0.02,
            amplitude: -4.0,
        }],
    };
    let (t, lowest) = wrapped.lowest_dip().unwrap();
    assert!((t - 0.99).abs() < 1e-9 && (lowest + 1.0).abs() < 1e-12);
    // Positive peaks only raise the profile above its base: no dip to search.
    let Reference::Gait(knee) = Reference::knee() else {
        panic!("a gait")
    };
    assert_eq!(knee.lowest_dip(), None);
}

#[test]
fn a_force_profile_below_zero_is_refused_naming_its_option() {
    let spec = |name: &str, options: &[(&str, Value)]| {
        let mut pairs = vec![("name", Value::Str(name.into()))];
        pairs.extend(options.iter().cloned());
        ReferenceSpec::from_value("reference", &map(&pairs))
    };
    let float = |key, v| [(key, Value::Float(v))];
    let table = [
        (
            "times",
            Value::List(vec![Value::Float(0.0), Value::Float(1.0)]),
        ),
        (
            "values",
            Value::List(vec![Value::Float(5.0), Value::Float(-1.0)]),
        ),
    ];
    for (name, options, named) in [
        ("constant", &float("value", -0.5)[..], "reference['value']"),
        ("step", &float("height", -6.0), "reference.height"),
        ("step", &float("base", -1.0), "reference.base"),
        ("multisine", &float("offset", 29.0), "reference.offset"),
        ("knee", &float("base", -1.0), "reference.base"),
        ("knee", &float("scale", -0.1), "reference.peaks"),
        ("random_gait", &float("base", -2.0), "reference['base']"),
        ("table", &table, "reference.table value[1]"),
    ] {
        match spec(name, options) {
            Err(Error::Invalid { name, message }) => {
                assert!(message.contains("a cable only pulls"), "{message}");
                assert_eq!(name, named);
            }
            other => panic!("{other:?}"),
        }
    }
    // At the bound, and the sweep (a speed profile for the open loop), are accepted.
    for (name, options) in [
        ("constant", float("value", 0.0)),
        ("step", float("height", -5.0)),
        ("multisine", float("offset", 30.0)),
        ("sweep", float("offset", -3.0)),
    ] {
        spec(name, &options).unwrap();
    }
}

proptest::proptest! {
    /// `Gait::lowest_dip` (or the base, below which positive peaks never go) is at most the
    /// least value of a grid of a hundredth of the narrowest width over the whole cycle, and
    /// the profile has that value at the time it names, within the cycle.
    #[test]
    fn the_lowest_value_of_any_gait_is_at_most_a_fine_grids(
        base in 0.0f64..50.0,
        peaks in proptest::collection::vec((0.0f64..1.0, 0.005f64..0.08, -40.0f64..40.0), 1..5),
    ) {
        let g = Gait {
            period: 1.0,
            base,
            peaks: peaks
                .iter()
                .map(|&(center, width, amplitude)| Peak { center, width, amplitude })
                .collect(),
        };
        let h = g.peaks.iter().map(|p| p.width).fold(f64::INFINITY, f64::min) / 100.0;
        let n = (1.0 / h).ceil() as usize;
        let grid = (0..n).map(|k| g.value(k as f64 * h)).fold(f64::INFINITY, f64::min);
        let lowest = match g.lowest_dip() {
            Some((t, v)) => {
                proptest::prop_assert!((0.0..1.0).contains(&t));
                proptest::prop_assert!((g.value(t) - v).abs() <= 1e-12 * (1.0 + v.abs()));
                v.min(base)
            }
            None => {
                proptest::prop_assert!(g.peaks.iter().all(|p| p.amplitude >= 0.0));
                base
            }
        };
        proptest::prop_assert!(lowest <= grid + 1e-9 * (1.0 + grid.abs()), "{lowest} > {grid}");
    }
}
