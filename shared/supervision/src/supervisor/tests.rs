//! The supervisor's rules as scenarios on fake processes and fake time.

use super::*;
use crate::process::Exit;
use chair_config::{Restart, RestartPolicy};
use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::rc::Rc;

const MS: u64 = 1_000_000;

/// Time that moves only when told (or slept through).
#[derive(Clone, Default)]
struct FakeClock(Rc<Cell<u64>>);

impl FakeClock {
    fn advance_ms(&self, ms: u64) {
        self.0.set(self.0.get() + ms * MS);
    }
}

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.0.get()
    }
    fn sleep_until_ns(&self, t_ns: u64) {
        self.0.set(self.0.get().max(t_ns));
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Running,
    Stopped,
    Exited(Exit),
}

/// Processes that exist only in a table: signals change their state as a
/// well-behaved service's would (SIGTERM: a clean exit), unless stubborn.
#[derive(Clone, Default)]
struct FakeProcs {
    table: Rc<RefCell<HashMap<u32, (ServiceId, State)>>>,
    next_pid: Rc<Cell<u32>>,
    signals: Rc<RefCell<Vec<(ServiceId, i32)>>>,
    stubborn: Rc<RefCell<Vec<ServiceId>>>,
    /// Each start: the service (its arguments are the launch's business).
    spawned: Rc<RefCell<Vec<ServiceId>>>,
    /// What a service said it failed with (its error file).
    errors: Rc<RefCell<Vec<(ServiceId, String)>>>,
}

impl FakeProcs {
    /// The running instance of `id` dies by itself (a crash).
    fn crash(&self, id: ServiceId) {
        for (sid, state) in self.table.borrow_mut().values_mut() {
            if *sid == id && *state == State::Running {
                *state = State::Exited(Exit::Signal(libc::SIGSEGV));
            }
        }
    }

    /// The running instance of `id` fails with `error` (exit code 1).
    fn fail(&self, id: ServiceId, error: &str) {
        self.errors.borrow_mut().push((id, error.into()));
        for (sid, state) in self.table.borrow_mut().values_mut() {
            if *sid == id && *state == State::Running {
                *state = State::Exited(Exit::Code(1));
            }
        }
    }

    fn finish(&self, id: ServiceId) {
        for (sid, state) in self.table.borrow_mut().values_mut() {
            if *sid == id && *state == State::Running {
                *state = State::Exited(Exit::Code(0));
            }
        }
    }

    fn starts_of(&self, id: ServiceId) -> usize {
        self.spawned.borrow().iter().filter(|s| **s == id).count()
    }

    fn signals_to(&self, id: ServiceId) -> Vec<i32> {
        self.signals
            .borrow()
            .iter()
            .filter(|(s, _)| *s == id)
            .map(|(_, sig)| *sig)
            .collect()
    }
}

impl Processes for FakeProcs {
    type Child = u32;

    fn spawn(&mut self, id: ServiceId, _args: &[String]) -> Result<u32> {
        let pid = self.next_pid.get() + 1;
        self.next_pid.set(pid);
        self.table.borrow_mut().insert(pid, (id, State::Running));
        self.spawned.borrow_mut().push(id);
        Ok(pid)
    }

    fn signal(&mut self, pid: &u32, signal: i32) {
        let mut table = self.table.borrow_mut();
        let (id, state) = table.get_mut(pid).expect("a child of ours");
        self.signals.borrow_mut().push((*id, signal));
        *state = match (signal, *state) {
            (_, State::Exited(e)) => State::Exited(e),
            (libc::SIGKILL, _) => State::Exited(Exit::Signal(libc::SIGKILL)),
            (libc::SIGSTOP, _) => State::Stopped,
            (libc::SIGCONT, _) => State::Running,
            (libc::SIGTERM, s) if self.stubborn.borrow().contains(id) => s,
            (libc::SIGTERM, _) => State::Exited(Exit::Code(0)),
            (_, s) => s,
        };
    }

    fn stopped(&mut self, pid: &u32) -> bool {
        self.table.borrow()[pid].1 == State::Stopped
    }

    fn try_exit(&mut self, pid: &mut u32) -> Result<Option<Exit>> {
        Ok(match self.table.borrow()[pid].1 {
            State::Exited(e) => Some(e),
            _ => None,
        })
    }

    fn kill(&mut self, pid: &mut u32) {
        self.signal(pid, libc::SIGKILL);
    }

    fn last_error(&mut self, id: ServiceId) -> Option<String> {
        self.errors
            .borrow()
            .iter()
            .rev()
            .find(|(s, _)| *s == id)
            .map(|(_, e)| e.clone())
    }
}

fn policy(max_restarts: u32) -> RestartPolicy {
    RestartPolicy {
        restart: Restart::OnFailure,
        max_restarts,
        window_s: 60.0,
        backoff_ms: 50.0,
    }
}

fn params(max_restarts: u32) -> SupervisionParams {
    SupervisionParams {
        lockstep_budget_ms: 2000.0,
        heartbeat_timeout_s: 3.0,
        io: policy(max_restarts),
        estimator: policy(max_restarts),
        controller: policy(max_restarts),
        logger: policy(max_restarts),
        viewer: policy(max_restarts),
    }
}

struct Bench {
    sup: Supervisor<FakeProcs, FakeClock>,
    procs: FakeProcs,
    clock: FakeClock,
}

/// The lab's set (io and plant essential, io finishing) or the chair's.
fn bench(max_restarts: u32, roles: Roles) -> Bench {
    let (procs, clock) = (FakeProcs::default(), FakeClock::default());
    let mut sup = Supervisor::new(&params(max_restarts), roles, procs.clone(), clock.clone());
    for id in [ServiceId::Estimator, ServiceId::Controller, ServiceId::Io] {
        sup.start(id, &[]).unwrap();
    }
    Bench { sup, procs, clock }
}

fn lab_roles() -> Roles {
    Roles {
        essential: vec![ServiceId::Io, ServiceId::Plant],
        finishes: Some(ServiceId::Io),
    }
}

impl Bench {
    /// Poll every 10 ms for `ms`, starting what the supervisor asks for.
    fn run_ms(&mut self, ms: u64) -> Result<()> {
        for _ in 0..ms / 10 {
            self.clock.advance_ms(10);
            for Action::Restart(id) in self.sup.poll(100, 90)? {
                self.sup.start(id, &["--again".into()])?;
            }
        }
        Ok(())
    }
}

#[test]
fn a_crashed_controller_is_restarted_after_its_backoff_and_its_readiness_recorded() {
    let mut b = bench(5, lab_roles());
    b.procs.crash(ServiceId::Controller);
    b.run_ms(10).unwrap();
    assert_eq!(
        b.procs.starts_of(ServiceId::Controller),
        1,
        "not before the backoff"
    );
    b.run_ms(50).unwrap();
    assert_eq!(b.procs.starts_of(ServiceId::Controller), 2);
    assert_eq!(b.sup.starts(ServiceId::Controller), 2);
    b.sup.ready(ServiceId::Controller, 107);
    assert_eq!(
        b.sup.records,
        [RestartRecord {
            service: ServiceId::Controller,
            down_tick: 100,
            ready_tick: Some(107)
        }]
    );
    assert!(b.sup.all_running());
}

#[test]
fn a_service_crashing_past_its_budget_stays_down_and_the_set_runs_on_without_it() {
    let mut b = bench(2, lab_roles());
    let mut gaps_ms = Vec::new();
    for _ in 0..3 {
        b.procs.crash(ServiceId::Estimator);
        let before = b.procs.starts_of(ServiceId::Estimator);
        let mut waited = 0;
        while b.procs.starts_of(ServiceId::Estimator) == before && waited < 2000 {
            b.run_ms(10).unwrap();
            waited += 10;
        }
        gaps_ms.push(waited);
    }
    // 50 ms, then 100 ms; the third crash is one too many within 60 s.
    assert_eq!(gaps_ms, [60, 110, 2000]);
    assert_eq!(b.sup.down_for_good(), [ServiceId::Estimator]);
    assert!(!b.sup.all_running());
    assert!(!b.sup.exited_cleanly(ServiceId::Estimator));
}

#[test]
fn an_essential_service_down_for_good_ends_the_supervision_naming_it() {
    let mut b = bench(0, lab_roles());
    b.procs.crash(ServiceId::Io);
    let e = b.run_ms(10).unwrap_err().to_string();
    assert!(e.contains("chair-io exited (signal 11)"), "{e}");
    assert!(e.contains("0 restarts within 60 s already spent"), "{e}");
}

#[test]
fn an_essential_service_failing_for_good_ends_the_supervision_with_its_own_error() {
    let mut b = bench(0, lab_roles());
    b.procs
        .fail(ServiceId::Io, "bus.toml: device drive_left: no DataType");
    let e = b.run_ms(10).unwrap_err().to_string();
    assert!(e.contains("chair-io exited (exit code 1)"), "{e}");
    assert!(
        e.contains("it failed with: bus.toml: device drive_left: no DataType"),
        "{e}"
    );
}

#[test]
fn io_finishing_its_scenario_is_not_a_failure_but_on_the_chair_it_is() {
    let mut b = bench(5, lab_roles());
    b.procs.finish(ServiceId::Io);
    b.run_ms(100).unwrap();
    assert!(b.sup.exited_cleanly(ServiceId::Io));
    assert!(b.sup.records.is_empty());
    // On the chair io never finishes: a clean exit is not restarted by an
    // on-failure policy and leaves the set without io.
    let mut chair = bench(5, Roles::default());
    chair.procs.finish(ServiceId::Io);
    chair.run_ms(100).unwrap();
    assert_eq!(chair.sup.down_for_good(), [ServiceId::Io]);
}

#[test]
fn a_stalled_service_is_resumed_after_its_duration_and_not_killed_as_silent_meanwhile() {
    let mut b = bench(5, lab_roles());
    b.sup.inject(&ProcessFault {
        service: ServiceId::Estimator,
        kind: ProcessFaultKind::Stall { duration_s: 1.0 },
    });
    let timeout = Duration::from_millis(200);
    for _ in 0..99 {
        b.run_ms(10).unwrap();
        b.sup.kill_if_silent(ServiceId::Estimator, Some(0), timeout);
    }
    assert_eq!(b.procs.signals_to(ServiceId::Estimator), [libc::SIGSTOP]);
    b.run_ms(20).unwrap();
    assert_eq!(
        b.procs.signals_to(ServiceId::Estimator),
        [libc::SIGSTOP, libc::SIGCONT]
    );
    // Still silent after the stall (heard last at 0 ms): now it is killed as hung.
    b.sup.kill_if_silent(ServiceId::Estimator, Some(0), timeout);
    assert_eq!(
        b.procs.signals_to(ServiceId::Estimator).last(),
        Some(&libc::SIGKILL)
    );
}

#[test]
fn a_service_heard_recently_is_left_alone_and_a_silent_one_killed() {
    let mut b = bench(5, lab_roles());
    let timeout = Duration::from_secs(3);
    b.clock.advance_ms(2500);
    b.sup.kill_if_silent(ServiceId::Controller, None, timeout);
    b.clock.advance_ms(1000);
    // Heard 0.5 s ago: fine; never heard since its start 3.5 s ago: hung.
    b.sup.kill_if_silent(
        ServiceId::Controller,
        Some(b.clock.now_ns() - 500 * MS),
        timeout,
    );
    assert!(b.procs.signals_to(ServiceId::Controller).is_empty());
    b.sup.kill_if_silent(ServiceId::Controller, None, timeout);
    assert_eq!(b.procs.signals_to(ServiceId::Controller), [libc::SIGKILL]);
    // Killed once: a process starved of the CPU takes its time to die, and
    // is neither killed nor told of again meanwhile (once every 10 ms, before).
    for _ in 0..10 {
        b.clock.advance_ms(10);
        b.sup.kill_if_silent(ServiceId::Controller, None, timeout);
    }
    assert_eq!(b.procs.signals_to(ServiceId::Controller), [libc::SIGKILL]);
}

#[test]
fn nothing_restarts_once_a_stop_began_and_a_stubborn_service_is_killed() {
    let mut b = bench(5, lab_roles());
    b.procs.crash(ServiceId::Controller);
    b.run_ms(10).unwrap();
    b.sup.begin_stop();
    b.run_ms(500).unwrap();
    assert_eq!(b.procs.starts_of(ServiceId::Controller), 1);
    b.procs.stubborn.borrow_mut().push(ServiceId::Estimator);
    let t0 = b.clock.now_ns();
    b.sup.stop_all();
    let waited = Duration::from_nanos(b.clock.now_ns() - t0);
    assert!(waited >= STOP_WITHIN, "waited {waited:?} before killing");
    assert_eq!(
        b.procs.signals_to(ServiceId::Estimator),
        [libc::SIGTERM, libc::SIGKILL]
    );
    assert_eq!(b.procs.signals_to(ServiceId::Io), [libc::SIGTERM]);
}

/// In lockstep io stops itself at a fault's tick; the supervisor waits
/// for that, carries the fault out and continues io, unless the fault
/// stalled io, whose own SIGCONT comes when the stall is over.
#[test]
fn io_held_for_a_fault_is_continued_unless_the_fault_stalls_it() {
    let mut b = bench(5, lab_roles());
    let none = Duration::ZERO;
    assert!(!b.sup.await_stopped(ServiceId::Io, none), "running");
    let hold = |b: &Bench| {
        for (id, state) in b.procs.table.borrow_mut().values_mut() {
            if *id == ServiceId::Io {
                *state = State::Stopped;
            }
        }
    };
    hold(&b);
    assert!(b.sup.await_stopped(ServiceId::Io, none));
    b.sup.resume(ServiceId::Io);
    assert_eq!(b.procs.signals_to(ServiceId::Io), [libc::SIGCONT]);
    hold(&b);
    b.sup.inject(&ProcessFault {
        service: ServiceId::Io,
        kind: ProcessFaultKind::Stall { duration_s: 0.5 },
    });
    b.sup.resume(ServiceId::Io);
    assert_eq!(
        b.procs.signals_to(ServiceId::Io),
        [libc::SIGCONT, libc::SIGSTOP]
    );
    b.run_ms(520).unwrap();
    assert_eq!(
        b.procs.signals_to(ServiceId::Io),
        [libc::SIGCONT, libc::SIGSTOP, libc::SIGCONT]
    );
}
