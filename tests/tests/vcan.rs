//! The socketcan transport against a real Linux CAN stack: `tools/vcan/run`
//! boots Debian 12's kernel in qemu with vcan0 and runs `tools/vcan/guest-test`
//! there (our transport with can-utils' candump and cansend; io and the plant
//! over vcan0, bit-identical to `chair sim`; the chair's CANopen master
//! booting python-canopen's devices and reading back every value they send;
//! the same devices' faults, an EMCY to Fault and a silent node, seen and
//! recovered from by io's bus monitor; their boot faults; a drive of the
//! chair, io with its estimator and controller, on them, commanding what it
//! commanded the simulated devices for the same readings; the devices as
//! strict as CANopenNode, and the same drive on hub drives built from
//! python-canopen's own e35.eds, changed only by a bus file).
//! Where qemu or the kernel cannot
//! be fetched, the harness exits non-zero and this test fails, saying why.

use std::process::Command;
use system_tests::repo_root;

#[test]
fn socketcan_transport_and_process_set_work_over_vcan_in_a_qemu_guest() {
    // tools/test has built every binary; a second cargo build here would
    // re-link them under the tests running beside this one.
    let o = Command::new(repo_root().join("tools/vcan/run"))
        .env("CHAIR_PREBUILT", "1")
        .output()
        .expect("run tools/vcan/run");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "the vcan harness failed (qemu, the kernel or a guest check):\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
    );
    for check in [
        "PASS canprobe send is seen by candump",
        "PASS cansend is received by canprobe",
        "PASS chair run over vcan0",
        "PASS run over vcan0 is bit-identical to chair sim",
        "PASS candump dropped no frame of run.candump",
        "PASS candump recorded every SYNC of the run (1 s at 100 Hz)",
        "PASS canopen: the master boots python-canopen's devices and runs 20 cycles",
        "PASS canopen: seven devices booted",
        "PASS canopen: every value python-canopen's devices send is read back",
        "PASS canopen strict: every SYNC had the length the devices' 0x1019 asks for",
        "PASS canopen strict: a drive rated otherwise than its file is read at boot",
        "PASS canopen strict: a SYNC without counter is refused by every device",
        "PASS canopen faults: the master boots the devices and runs through their faults",
        "PASS canopen faults: python-canopen's EMCY 0x2310 is told",
        "PASS canopen faults: the drive's Fault is seen in its statusword",
        "PASS canopen faults: reset at rest, again after a second while the cause lasted",
        "PASS canopen faults: the reset that took cleared the emergency",
        "PASS canopen faults: the other drive was quick stopped and enabled again",
        "PASS canopen faults: the faulted drive enabled again",
        "PASS canopen faults: a silent inclinometer's heartbeat is lost",
        "PASS canopen faults: and it is back when it beats again",
        "PASS canopen faults: an error-passive error frame is told",
        "PASS canopen faults: a bus-off error frame is told",
        "PASS canopen faults: and the bus back",
        "PASS canopen boot faults: the boot fails",
        "PASS canopen boot faults: three devices did not boot",
        "PASS canopen boot faults: a device 2 s late boots",
        "PASS canopen boot faults: a device past the boot-up timeout is named",
        "PASS canopen boot faults: a wrong identity is refused by node and object",
        "PASS canopen boot faults: an SDO abort in configuration is named by node and object",
        "PASS canopen drive: chair run on python-canopen's devices",
        "PASS candump dropped no frame of run-python.candump",
        "PASS canopen e35: chair run on drives built from python-canopen's e35.eds",
        "PASS candump dropped no frame of run-e35.candump",
        "PASS canopen e35: the command stream = chair sim's",
        "PASS canopen e35: SYNCs without counter",
        "PASS canopen e35: every device took every SYNC",
        "PASS canopen e35: io computes with the drives' rated torque, told as unlike their file",
        "PASS canopen drive: as many SYNC and command frames as with the simulated devices",
        "PASS canopen drive: every command frame the same as the simulated devices got",
        "PASS canopen drive: the command stream = chair sim's",
    ] {
        assert!(stdout.contains(check), "missing `{check}` in:\n{stdout}");
    }
}
