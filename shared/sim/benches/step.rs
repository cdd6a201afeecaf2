//! One control step: estimator + controller, on a realistic sample stream.
//! The baseline in the same run is the estimator alone, so the controller's
//! share can be read as a ratio.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use onboard::control::Controller;
use onboard::estimator::Estimator;
use std::hint::black_box;

fn step(c: &mut Criterion) {
    let cfg = common::shipped_config();
    let samples = common::samples(&cfg, 20_000);
    let mut g = c.benchmark_group("control_step");
    g.bench_function("estimator", |b| {
        let mut est = Estimator::new(cfg.onboard()).unwrap();
        let mut i = 0;
        b.iter(|| {
            let e = est.step(black_box(&samples[i % samples.len()]));
            i += 1;
            black_box(e)
        })
    });
    g.bench_function("estimator+controller", |b| {
        let mut est = Estimator::new(cfg.onboard()).unwrap();
        let mut ctl = Controller::new(cfg.onboard());
        let mut i = 0;
        b.iter(|| {
            let s = black_box(&samples[i % samples.len()]);
            let e = est.step(s);
            i += 1;
            black_box(ctl.step(s, &e))
        })
    });
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
