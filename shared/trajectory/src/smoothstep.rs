//! The quintic smooth-step S(u) = 10u³ − 15u⁴ + 6u⁵ of CONTROL.md §4.1, with S' and S''.

/// (S, S', S'') at u; S = 0 before 0, 1 after 1, derivatives 0 outside [0, 1].
pub fn smoothstep(u: f64) -> (f64, f64, f64) {
    if u <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let u2 = u * u;
        let u3 = u2 * u;
        (
            10.0 * u3 - 15.0 * u3 * u + 6.0 * u3 * u2,
            30.0 * u2 - 60.0 * u3 + 30.0 * u2 * u2,
            60.0 * u - 180.0 * u2 + 120.0 * u3,
        )
    }
}

/// A transition over [t0, t0 + duration] at time t: (value, d/dt, d²/dt²).
pub fn transition(t: f64, t0: f64, duration: f64) -> (f64, f64, f64) {
    let (s, ds, dds) = smoothstep((t - t0) / duration);
    (s, ds / duration, dds / (duration * duration))
}
