//! Backward tip (issue 17, begun): the plant's pitch about the rear axle and
//! the safety layer's anti-tip rule. On 8 degrees an active setup pushed
//! gently keeps its casters down unassisted; with assist and the rule off
//! the chair goes over (to the anti-tippers' 30 degrees: the model shows the
//! danger); with the rule on (the scenario's setting) no mode lifts them.

use system_tests::{num, sim};

#[test]
fn on_eight_degrees_the_anti_tip_rule_keeps_an_active_users_casters_down() {
    let d = tempfile::tempdir().unwrap();
    let pitch =
        |s: &serde_json::Value, mode: &str| num(s, &format!("by_mode.{mode}.safety.max_pitch_deg"));
    let lifted =
        |s: &serde_json::Value, mode: &str| num(s, &format!("by_mode.{mode}.safety.caster_lift_s"));
    let off = sim(
        "tip-uphill-active",
        &d.path().join("off"),
        &["--set", "safety.anti_tip.enabled=false"],
    );
    assert!(
        pitch(&off, "none") < 0.5,
        "unassisted: {} deg",
        pitch(&off, "none")
    );
    for mode in ["adaptive", "proportional"] {
        assert!(
            pitch(&off, mode) > 25.0,
            "{mode} without the rule: {} deg",
            pitch(&off, mode)
        );
        assert!(lifted(&off, mode) > 1.0, "{mode}: {} s", lifted(&off, mode));
    }
    let on = sim("tip-uphill-active", &d.path().join("on"), &[]);
    for mode in ["adaptive", "proportional", "none"] {
        assert!(
            pitch(&on, mode) < 0.5,
            "{mode} with the rule: {} deg",
            pitch(&on, mode)
        );
        assert_eq!(lifted(&on, mode), 0.0, "{mode}");
    }
}
