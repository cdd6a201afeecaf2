//! Backward tip (issue 17, begun): the plant's pitch about the rear axle
//! shows the danger an assist without an anti-tip rule puts an active user
//! in. On 8 degrees, a gentle push alone keeps the casters down; the same
//! push with assist lifts them and the chair goes over (to the anti-tippers'
//! 30 degrees). When the anti-tip rule exists, its run must keep them down.

use system_tests::{num, sim};

#[test]
fn on_eight_degrees_the_assist_without_an_anti_tip_rule_tips_an_active_user_over() {
    let d = tempfile::tempdir().unwrap();
    let s = sim("tip-uphill-active", d.path(), &[]);
    let pitch = |mode: &str| num(&s, &format!("by_mode.{mode}.safety.max_pitch_deg"));
    let lifted = |mode: &str| num(&s, &format!("by_mode.{mode}.safety.caster_lift_s"));
    assert!(pitch("none") < 0.5, "unassisted: {} deg", pitch("none"));
    assert_eq!(lifted("none"), 0.0);
    for mode in ["adaptive", "proportional"] {
        assert!(pitch(mode) > 25.0, "{mode}: {} deg", pitch(mode));
        assert!(lifted(mode) > 1.0, "{mode}: {} s", lifted(mode));
    }
}
