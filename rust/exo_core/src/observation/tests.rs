//! Tests of the observation layout.

use super::*;

#[test]
fn names_and_scales_follow_the_options() {
    let layout = ObservationLayout::new(&LayoutOptions {
        preview: vec![0.01, 0.1],
        travel: true,
        base: true,
        estimate: true,
        friction: true,
    });
    assert_eq!(
        layout.names(),
        [
            "force_measured",
            "force_ref",
            "force_ref_d1",
            "force_ref_d2",
            "force_ref_d3",
            "force_ref_preview_10ms",
            "force_ref_preview_100ms",
            "tracking_error",
            "speed_measured",
            "command",
            "travel",
            "phase_sin",
            "phase_cos",
            "base_command",
            "stiffness_estimate",
            "stiffness_std",
            "hysteresis_width",
            "mu_theta_estimate",
        ]
    );
    assert_eq!(layout.scales().len(), layout.dim());
    assert_eq!(
        ObservationLayout::from_names(&layout.names()).unwrap(),
        layout
    );
}

#[test]
fn the_decoder_reads_what_the_writer_wrote() {
    for options in [
        LayoutOptions::default(),
        LayoutOptions {
            preview: vec![0.05],
            travel: true,
            base: true,
            estimate: true,
            friction: true,
        },
    ] {
        let layout = ObservationLayout::new(&options);
        let reference = Reference::knee();
        let q = Quantities {
            time: 0.3,
            reference: &reference,
            reference_now: reference.eval(0.3),
            force_measured: 42.0,
            speed_measured: -3.0,
            command: 2.5,
            travel: 0.7,
            phase: (0.6, 0.8),
            base_command: 1.0,
            stiffness: (8000.0, 300.0),
            hysteresis: (6.0e-6, 0.6),
        };
        let mut obs = vec![0.0; layout.dim()];
        layout.write(&q, &mut obs);
        let m = layout.decode(&obs);
        approx::assert_relative_eq!(m.force, 42.0, max_relative = 1e-6);
        approx::assert_relative_eq!(m.speed, -3.0, max_relative = 1e-6);
        approx::assert_relative_eq!(m.command, 2.5, max_relative = 1e-6);
        for k in 0..4 {
            approx::assert_relative_eq!(m.reference[k], q.reference_now[k], max_relative = 1e-6);
        }
    }
}

#[test]
fn the_writer_puts_each_entry_where_the_layout_names_it() {
    let layout = ObservationLayout::new(&LayoutOptions {
        preview: vec![0.02, 0.07, 0.15],
        travel: true,
        base: true,
        estimate: true,
        friction: true,
    });
    let reference = Reference::knee();
    let q = Quantities {
        time: 0.41,
        reference: &reference,
        reference_now: reference.eval(0.41),
        force_measured: 37.0,
        speed_measured: 4.0,
        command: -1.5,
        travel: 0.9,
        phase: (0.28, 0.96),
        base_command: 2.0,
        stiffness: (12000.0, 150.0),
        hysteresis: (4.0e-6, 0.4),
    };
    let mut obs = vec![f32::NAN; layout.dim()];
    layout.write(&q, &mut obs);
    let mut horizons = [0.02, 0.07, 0.15].into_iter();
    for (i, spec) in layout.specs().enumerate() {
        let horizon = match spec.presence {
            Presence::PerPreview => horizons.next().unwrap(),
            _ => 0.0,
        };
        let expected = ((spec.value)(&q, horizon) / spec.scale) as f32;
        assert_eq!(
            obs[i].to_bits(),
            expected.to_bits(),
            "{}",
            layout.names()[i]
        );
    }
}

#[test]
fn unknown_or_misordered_names_are_errors() {
    let err = ObservationLayout::from_names(&["force_measured", "nope"]).unwrap_err();
    assert!(
        err.to_string().contains("unknown observation entry `nope`"),
        "{err}"
    );
    let mut names = ObservationLayout::with_preview(0).names();
    names.swap(0, 1);
    let err = ObservationLayout::from_names(&names).unwrap_err();
    assert!(err.to_string().contains("in this order"), "{err}");
}
