//! A process SIGKILLed while iceoryx2 creates one of its dynamic-storage segments (a service's
//! `.dynamic` config, a port-to-port `.connection`) leaves it half-made: empty (killed before it
//! was sized) or sized but write-only (killed before it was initialised). Whoever opens it next
//! must give up after its creation timeout instead of waiting for ever: creating a node (its
//! dead-node cleanup opens the dead node's services), opening a service for a subscriber, and a
//! publisher's connection update in the slack of a cycle.
//!
//! iceoryx2-cal 0.9.3 retried an empty segment without a timeout (`third_party/PATCHES.md`): with
//! the unpatched crate the `Empty` cases hang, and the watchdog fails them.

use delta_integration_tests::Sandbox;
use delta_protocol::registry::IO_STATE;
use delta_service::{Cell, CommonArgs, Role};
use iceoryx2::prelude::{NodeBuilder, SignalHandlingMode, ipc};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The cycle processes' creation timeout in these tests.
const CYCLE_TIMEOUT_MS: u32 = 20;
/// A call that has not returned after this long hangs.
const WATCHDOG: Duration = Duration::from_secs(10);
/// `delta_service`'s connection counters are per process: the tests of this file take turns.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Which half-made state a killed creator left (iceoryx2-cal's `create_impl` makes the segment
/// write-only, sizes it, initialises it, then makes it readable).
#[derive(Debug, Clone, Copy)]
enum Leftover {
    /// Killed between creating and sizing the segment.
    Empty,
    /// Killed between sizing and initialising it.
    SizedUninitialised,
}

/// The sized one first: it has always had its timeout, so an unpatched build fails only on `Empty`.
const LEFTOVERS: [Leftover; 2] = [Leftover::SizedUninitialised, Leftover::Empty];

/// Replaces the segment at `path` with what a creator killed at `leftover` leaves.
fn leave_half_created(path: &Path, leftover: Leftover) {
    let size = std::fs::metadata(path).unwrap().len();
    std::fs::remove_file(path).unwrap();
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o200)
        .open(path)
        .unwrap();
    // The umask may have cleared bits of `mode`; the creator's are exactly write-only.
    file.set_permissions(std::fs::Permissions::from_mode(0o200))
        .unwrap();
    if let Leftover::SizedUninitialised = leftover {
        file.set_len(size).unwrap();
    }
}

/// The one segment of `sandbox` in /dev/shm whose name ends in `suffix`.
fn only_segment(sandbox: &Sandbox, suffix: &str) -> PathBuf {
    let found: Vec<String> = sandbox
        .shm_leftovers()
        .into_iter()
        .filter(|n| n.ends_with(suffix))
        .collect();
    assert_eq!(found.len(), 1, "{suffix} segments: {found:?}");
    Path::new("/dev/shm").join(&found[0])
}

/// Runs `work` on a thread of its own and returns its result, or fails the test when it has not
/// returned within [`WATCHDOG`]. The hung thread is left behind; the sandbox's removal of its
/// segments lets it end.
fn under_watchdog<R: Send + 'static>(what: &str, work: impl FnOnce() -> R + Send + 'static) -> R {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(work());
    });
    match rx.recv_timeout(WATCHDOG) {
        Ok(r) => r,
        Err(_) => panic!("{what} has not returned within {WATCHDOG:?}: it hangs"),
    }
}

/// A cell configuration for `sandbox` with [`CYCLE_TIMEOUT_MS`], and the arguments that open it.
fn cell_args(sandbox: &Sandbox) -> CommonArgs {
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    let shipped = "cycle_creation_timeout_ms = 5 ";
    assert_eq!(
        text.matches(shipped).count(),
        1,
        "the shipped config sets `{shipped}`"
    );
    let text = text.replacen(
        shipped,
        &format!("cycle_creation_timeout_ms = {CYCLE_TIMEOUT_MS} "),
        1,
    );
    let path = sandbox.out.join("cycle-timeout.toml");
    std::fs::write(&path, text).unwrap();
    CommonArgs {
        config: Some(path),
        ipc_root: Some(sandbox.root.clone()),
        ipc_prefix: Some(sandbox.prefix.clone()),
        ..CommonArgs::default()
    }
}

#[test]
fn a_publishers_connection_update_gives_up_on_a_half_created_connection() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for leftover in LEFTOVERS {
        let sandbox = Sandbox::new("half-connection");
        let args = cell_args(&sandbox);
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let (broken_tx, broken_rx) = std::sync::mpsc::channel::<()>();
        // The publisher's side runs on the watched thread (ports are !Send); the test thread
        // breaks the subscriber's connection segment in between.
        let worker = std::thread::spawn(move || {
            let cell = Cell::open(&args).unwrap();
            let node = cell.node(Role::SimIo).unwrap();
            assert_eq!(
                node.config().global.creation_timeout,
                Duration::from_millis(u64::from(CYCLE_TIMEOUT_MS))
            );
            let publisher = IO_STATE
                .open(&node, &cell.name)
                .unwrap()
                .publisher_builder()
                .set_degradation_handler(delta_service::count_failed_connections)
                .create()
                .unwrap();
            let observer = cell.node(Role::Status).unwrap();
            let _subscriber = IO_STATE
                .open(&observer, &cell.name)
                .unwrap()
                .subscriber_builder()
                .create()
                .unwrap();
            tx.send(()).unwrap();
            broken_rx.recv().unwrap();
            let failures = delta_service::connection_failures();
            let start = Instant::now();
            delta_service::connect_new_subscribers(&publisher);
            let took = start.elapsed();
            (
                took,
                delta_service::connection_failures() - failures,
                delta_service::longest_connection_update_us(),
            )
        });
        rx.recv_timeout(WATCHDOG).expect("publisher and subscriber");
        leave_half_created(&only_segment(&sandbox, ".connection"), leftover);
        broken_tx.send(()).unwrap();
        let (took, failed, longest_us) =
            under_watchdog("connect_new_subscribers", move || worker.join().unwrap());
        assert_eq!(failed, 1, "{leftover:?}: the failed connection is counted");
        assert!(
            took >= Duration::from_millis(u64::from(CYCLE_TIMEOUT_MS)),
            "{leftover:?}: gave up after {took:?}, before the creation timeout"
        );
        assert!(
            longest_us >= took.as_secs_f64() * 1e6 * 0.99,
            "{leftover:?}: longest update {longest_us} µs, this one took {took:?}"
        );
        eprintln!("{leftover:?}: connection update gave up after {took:?}");
    }
}

#[test]
fn opening_a_service_gives_up_on_a_half_created_dynamic_config() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for leftover in LEFTOVERS {
        let sandbox = Sandbox::new("half-dynamic");
        let args = cell_args(&sandbox);
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let (broken_tx, broken_rx) = std::sync::mpsc::channel::<()>();
        let worker = std::thread::spawn(move || {
            let cell = Cell::open(&args).unwrap();
            let creator = cell.node(Role::Planner).unwrap();
            let _service = IO_STATE.open(&creator, &cell.name).unwrap();
            let opener = cell.node(Role::Controller).unwrap();
            tx.send(()).unwrap();
            broken_rx.recv().unwrap();
            let start = Instant::now();
            let opened = IO_STATE
                .open(&opener, &cell.name)
                .map(|s| s.subscriber_builder().create().is_ok());
            (start.elapsed(), opened.map_err(|e| e.to_string()))
        });
        rx.recv_timeout(WATCHDOG).expect("the service");
        leave_half_created(&only_segment(&sandbox, ".dynamic"), leftover);
        broken_tx.send(()).unwrap();
        let (took, opened) = under_watchdog("opening io/state", move || worker.join().unwrap());
        assert!(
            opened.is_err(),
            "{leftover:?}: a service without its dynamic config opened: {opened:?}"
        );
        eprintln!(
            "{leftover:?}: opening gave up after {took:?}: {}",
            opened.unwrap_err()
        );
    }
}

/// Environment variable that makes [`dead_node_process`] a service-creating child process.
const CHILD_ENV: &str = "DELTA_HALF_CREATED_CHILD";

#[test]
#[ignore = "child process of creating_a_node_cleans_up_a_dead_node_with_a_half_created_service"]
fn dead_node_process() {
    let Ok(spec) = std::env::var(CHILD_ENV) else {
        return;
    };
    let (root, prefix) = spec.split_once('|').unwrap();
    let ipc = delta_protocol::ipc_config(Path::new(root), prefix).unwrap();
    let cell = delta_protocol::CellName::new("cell0").unwrap();
    let node = delta_service::node::create_node("doomed.cell0", &ipc, SignalHandlingMode::Disabled)
        .unwrap();
    let _publisher = IO_STATE
        .open(&node, &cell)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    println!("ready");
    std::thread::sleep(Duration::from_secs(60));
}

fn spawn_dead_node_process(sandbox: &Sandbox) -> Child {
    let spec = format!("{}|{}", sandbox.root.display(), sandbox.prefix);
    Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "dead_node_process", "--ignored", "--nocapture"])
        .env(CHILD_ENV, spec)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn creating_a_node_cleans_up_a_dead_node_with_a_half_created_service() {
    use std::io::BufRead;
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for leftover in LEFTOVERS {
        let sandbox = Sandbox::new("half-dead-node");
        let args = cell_args(&sandbox);
        let mut child = spawn_dead_node_process(&sandbox);
        let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
        let ready = lines.find(|l| l.as_ref().is_ok_and(|l| l.trim() == "ready"));
        assert!(ready.is_some(), "the child did not create its service");
        child.kill().unwrap();
        child.wait().unwrap();
        leave_half_created(&only_segment(&sandbox, ".dynamic"), leftover);
        // iceoryx2's own node creation, without delta_protocol's removal of half-created
        // segments first: its dead-node cleanup opens the dead node's service.
        let (took, created) = under_watchdog("creating a node", move || {
            let cell = Cell::open(&args).unwrap();
            let start = Instant::now();
            let created = NodeBuilder::new()
                .config(&cell.node_config(Role::Controller))
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map(|_| ())
                .map_err(|e| format!("{e:?}"));
            (start.elapsed(), created)
        });
        assert!(created.is_ok(), "{leftover:?}: {created:?}");
        eprintln!("{leftover:?}: node created in {took:?}");
    }
}
