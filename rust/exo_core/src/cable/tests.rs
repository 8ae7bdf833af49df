//! Tests of the cable's friction law and its exact solve.

use super::*;
use approx::assert_relative_eq;

fn cable() -> Cable {
    Cable::new(2.0e5, 9523.8, 2.0e5)
}

#[test]
fn steady_sliding_gives_the_capstan_ratio() {
    for mu in [0.2, 0.56, 1.0, 1.2] {
        let mut c = cable();
        let mut a = 0.0;
        for _ in 0..20000 {
            a += 1e-6;
            c.solve(a, mu);
        }
        assert_relative_eq!(
            c.tension_distal / c.tension_motor,
            (-mu).exp(),
            max_relative = 1e-9
        );
        for _ in 0..60000 {
            a -= 1e-7;
            c.solve(a, mu);
        }
        assert_relative_eq!(
            c.tension_distal / c.tension_motor,
            mu.exp(),
            max_relative = 1e-9
        );
    }
}

#[test]
fn steady_sliding_at_speed_gives_the_raised_capstan_ratio() {
    for (mu, beta, v) in [
        (0.56, 2.0, 0.1),
        (0.2, 0.5, 0.4),
        (1.0, 10.0, 0.05),
        (0.0, 1.0, 0.3),
    ] {
        let factor = 1.0 + beta * v;
        let (c_plus, c_minus) = speed_capstan_factors(f64::exp_m1(mu), beta, v);
        let mut c = cable();
        let mut a = 0.0;
        for _ in 0..20000 {
            a += 1e-6;
            c.solve_with(a, c_plus, c_minus);
        }
        let pulling = c.tension_distal / c.tension_motor;
        assert_relative_eq!(pulling, (-mu).exp() / factor, max_relative = 1e-9);
        // The factors depend on the speed's magnitude only.
        let (c_plus, c_minus) = speed_capstan_factors(f64::exp_m1(mu), beta, -v);
        for _ in 0..100_000 {
            a -= 1e-7;
            c.solve_with(a, c_plus, c_minus);
        }
        let releasing = c.tension_distal / c.tension_motor;
        assert_relative_eq!(releasing, mu.exp() * factor, max_relative = 1e-9);
    }
}

#[test]
fn speed_factors_at_rest_are_those_of_the_plant() {
    for mu in [0.0, 0.2, 0.56, 1.0, 3.0] {
        let c_plus = f64::exp_m1(mu);
        let c_minus = c_plus / (1.0 + c_plus);
        for (beta, v) in [(0.0, 0.7), (2.0, 0.0), (2.0, -0.0)] {
            let (p, m) = speed_capstan_factors(c_plus, beta, v);
            assert_eq!(
                (p.to_bits(), m.to_bits()),
                (c_plus.to_bits(), c_minus.to_bits())
            );
        }
        // Faster sliding, more friction either way; the lower factor stays below 1.
        let (p, m) = speed_capstan_factors(c_plus, 10.0, 1e3);
        assert!(p > c_plus && m > c_minus && m < 1.0, "{p} {m}");
    }
}

#[test]
fn held_position_does_not_creep() {
    let mut c = cable();
    for i in 1..=1000 {
        c.solve(i as f64 * 1e-5, 0.56);
    }
    let held = c;
    for _ in 0..100_000 {
        c.solve(1000.0 * 1e-5, 0.56);
        assert_eq!(c.node_position(), held.node_position());
        assert_eq!(c.tension_distal, held.tension_distal);
        assert_eq!(c.tension_motor, held.tension_motor);
        // At the capstan bound the stick and slip branches agree to round-off.
        assert_relative_eq!(c.friction, held.friction, max_relative = 1e-12);
    }
}

#[test]
fn zero_friction_is_a_series_spring() {
    let mut c = cable();
    for a in [1e-3, 3e-3, 2e-3, 5e-4, 4e-3] {
        c.solve(a, 0.0);
        let k = 2.0e5 * 9523.8 / (2.0e5 + 9523.8);
        assert_relative_eq!(c.tension_distal, k * a, max_relative = 1e-9);
        assert_relative_eq!(c.tension_motor, c.tension_distal, max_relative = 1e-9);
    }
}

#[test]
fn tautening_again_restores_the_tangent_stiffness() {
    // Pull, let the motor side go slack, pull again: once taut, the implicit motor update
    // must see the cable's stiffness again, also on the piece of the law it left.
    let mut c = cable();
    let mut taut_tangents = Vec::new();
    // A random walk of the motor end around the slack point.
    let mut state = 12345u64;
    let mut a = 0.0;
    let path: Vec<f64> = (0..200_000)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            a += ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2e-5;
            a = a.clamp(-1e-3, 3e-3);
            a
        })
        .collect();
    for a in path {
        c.solve(a, 0.56);
        if c.tension_motor > 0.0 {
            taut_tangents.push(c.tangent_stiffness);
        }
    }
    assert!(taut_tangents.len() > 100);
    assert!(
        taut_tangents.iter().all(|&k| k > 0.0),
        "a taut cable with zero tangent stiffness"
    );
}

#[test]
fn slack_cable_carries_nothing() {
    let mut c = cable();
    c.solve(1e-3, 0.56);
    c.solve(-1e-3, 0.56);
    assert_eq!(c.tension_motor, 0.0);
    assert_eq!(c.tension_distal, 0.0);
    assert_eq!(c.friction, 0.0);
}
