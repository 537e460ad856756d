//! The log writer driven directly, on a virtual clock: no sockets, no writer thread, a
//! fresh SQLite database in a temporary folder. Requests go in through `store`,
//! `control` and `tick` with the `Instant`s a test chooses; what a bridge would hear is
//! read from its connection's [`Link`].

use super::*;
use crate::db::fields::NewField;
use crate::db::implements::NewImplement;
use crate::db::log::SLOTS;
use crate::error::AppError;
use crate::live::lock;
use crate::live::session::BootRefused;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::odometry::ImplementSpec;
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::units::Direction;
use wheelgrid_core::wire::{Close, Command};

/// The rate every cell of the test field is prescribed, kg/ha.
const RATE: f64 = 120.0;
/// How fast the test tractor drives, m/s.
const SPEED_M_S: f64 = 2.0;
/// The wheel of [`ImplementSpec::study`]: its diameter, metres.
const WHEEL_M: f64 = 0.62;

/// A writer on a fresh database, with one registered device, on a virtual clock.
struct Bench {
    engine: Engine,
    device_id: i64,
    field_id: i64,
    implement_id: i64,
    version_id: i64,
    prescription: Arc<Prescription>,
    grid: GridSpec,
    start: Instant,
    now: Instant,
    next_conn: u64,
    // The writer's queue, which these tests never use but must keep open.
    _queue: flume::Receiver<Request>,
    // Held for the database's lifetime.
    _dir: tempfile::TempDir,
}

impl Bench {
    async fn new() -> Bench {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let url = format!("sqlite://{}", dir.path().join("wheelgrid.db").display());
        let db = crate::db::Db::open(&url).await.expect("the database opens");
        let device_id = db::devices::insert(&db.write, "Tractor 1", "token-hash")
            .await
            .expect("a device")
            .id;
        let grid = GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: 7,
            cells_across: 2,
        };
        let field = NewField {
            name: "North 12".into(),
            cell_length_m: grid.cell_length_m,
            cell_width_m: grid.cell_width_m,
            lean_deg: grid.lean_deg,
            cells_along: i64::from(grid.cells_along),
            cells_across: i64::from(grid.cells_across),
            origin: None,
            marks_m: Vec::new(),
            row_length_m: None,
        };
        let field_id = db::fields::insert(&db.write, &field)
            .await
            .expect("a field");
        let spec = ImplementSpec::study();
        let implement = NewImplement {
            name: "Spreader".into(),
            working_width_m: spec.working_width_m,
            wheel_diameter_m: spec.wheel_diameter_m,
            sensors: r#"[{"name":"encoder","pulses_per_rev":360},{"name":"proximity","pulses_per_rev":30}]"#.into(),
            primary_sensor: spec.primary_sensor.clone(),
            metering_delay_s: 0.0,
            sections: "[]".into(),
        };
        let implement_id = db::implements::insert(&db.write, &implement)
            .await
            .expect("an implement");
        let checked = FieldGrid::new(grid).expect("a grid");
        let prescription =
            Arc::new(Prescription::uniform(&checked, "kg/ha", RATE, 5_000.0).expect("valid"));
        let version_id =
            db::prescriptions::put(&db.write, field_id, &prescription.to_stored(), "json")
                .await
                .expect("a prescription");
        let (requests, queue) = flume::bounded(QUEUE);
        let hub = Arc::new(Hub::new(db.clone(), requests));
        let config = EngineConfig {
            db,
            min_free_bytes: 0,
            wal: Default::default(),
            chained: true,
        };
        let engine = Engine::start(hub, config, Vec::new(), Vec::new()).expect("the writer");
        let start = Instant::now();
        Bench {
            engine,
            device_id,
            field_id,
            implement_id,
            version_id,
            prescription,
            grid,
            start,
            now: start,
            next_conn: 1,
            _queue: queue,
            _dir: dir,
        }
    }

    /// Moves the virtual clock to `ms` after the start.
    fn at(&mut self, ms: u64) -> &mut Bench {
        self.now = self.start + Duration::from_millis(ms);
        self
    }

    /// The writer's tick at `ms` after the start.
    fn tick(&mut self, ms: u64) {
        self.at(ms);
        self.engine.tick(self.now);
    }

    /// A new connection of the device, its hello answered: the link and its boot's id.
    fn connect(&mut self, protocol: u32) -> (Arc<Link>, i64) {
        let link = Arc::new(Link::new(self.next_conn, self.device_id));
        self.next_conn += 1;
        let opened = self.open_boot(&link, protocol).expect("the boot opens");
        assert_eq!(opened.sensors[..], ["encoder", "proximity"]);
        (link, opened.boot_id)
    }

    fn open_boot(&mut self, link: &Arc<Link>, protocol: u32) -> Result<BootOpened, BootRefused> {
        let (reply, mut answer) = oneshot::channel();
        self.engine.control(
            self.now,
            Request::OpenBoot {
                link: link.clone(),
                name: "b1".into(),
                sensors: vec!["encoder".into(), "proximity".into()],
                protocol,
                reply,
            },
        );
        answer.try_recv().expect("answered at once")
    }

    /// Starts a job on the device, as the office does.
    fn start_job(&mut self) -> i64 {
        let setup = JobSetup {
            grid: self.grid,
            origin: None,
            implement: ImplementSpec::study(),
            coefficients: BTreeMap::new(),
            start_direction: Direction::Forward,
            marks_m: Vec::new(),
            row_length_m: None,
            residual_per_m: 0.0,
            kg_per_pulse: None,
            off_rate: wheelgrid_core::job::DEFAULT_OFF_RATE,
        };
        let config = setup
            .config(&self.prescription, 5_000.0)
            .expect("a job config");
        let job = NewJob {
            name: "North 12, spring".into(),
            field_id: self.field_id,
            implement_id: self.implement_id,
            device_id: self.device_id,
            calibration_id: None,
            coefficient: None,
            start_direction: wheelgrid_core::units::Direction::Forward,
            setup: serde_json::to_string(&setup).expect("JSON"),
            prescription_version_id: self.version_id,
            first_log_id: 0,
            product_id: None,
        };
        let row = self.ask(|reply| Request::StartJob {
            job,
            setup,
            config: Box::new(config),
            reply,
        });
        row.expect("the job starts").id
    }

    /// A control request's answer, which the writer gives before it returns.
    fn ask<T: std::fmt::Debug>(
        &mut self,
        make: impl FnOnce(oneshot::Sender<AppResult<T>>) -> Request,
    ) -> AppResult<T> {
        let (reply, mut answer) = oneshot::channel();
        self.engine.control(self.now, make(reply));
        answer.try_recv().expect("answered at once")
    }

    /// Stores the samples `seqs` of `boot` from `link` as one batch, the tractor driving
    /// at [`SPEED_M_S`] from the start, one sample every 100 ms of its clock.
    fn samples(&mut self, link: &Arc<Link>, boot: i64, seqs: impl IntoIterator<Item = u64>) {
        let batch = seqs
            .into_iter()
            .map(|seq| Request::Log {
                link: link.clone(),
                entry: sample(self.device_id, boot, seq),
                fresh: true,
                queued: std::time::Instant::now(),
            })
            .collect();
        self.engine.store(self.now, batch);
    }

    /// How many entries the device's log holds.
    fn logged(&self) -> usize {
        let mut n = 0;
        self.engine
            .db
            .scan(self.device_id, 0, None, |_| n += 1)
            .expect("the log reads");
        n
    }

    /// The running job's last seq fed and last log position fed.
    fn fed(&self, job_id: i64) -> (u64, i64) {
        let live = lock(&self.engine.jobs[&job_id]);
        (live.last_seq, live.last_id)
    }
}

/// Sample `seq`, taken at `100 (seq - 1)` ms of the bridge's clock, driving at
/// [`SPEED_M_S`]: the counts of the study implement's two sensors (encoder, proximity).
fn sample(device_id: i64, boot: i64, seq: u64) -> NewEntry {
    let t_ms = 100 * (seq - 1);
    let metres = SPEED_M_S * t_ms as f64 / 1000.0;
    let pulses = |per_rev: f64| (metres / (PI * WHEEL_M) * per_rev).round() as u32;
    let mut counts = [None; SLOTS];
    counts[0] = Some(pulses(360.0));
    counts[1] = Some(pulses(30.0));
    NewEntry::sample(device_id, boot, seq, t_ms, counts)
}

/// A command with its seq left out, to compare what two commands say.
fn said(command: &Command) -> Command {
    Command {
        seq: 0,
        ..command.clone()
    }
}

#[tokio::test]
async fn a_resend_is_acked_but_stored_once() {
    let mut b = Bench::new().await;
    let (link, boot) = b.connect(1);
    b.samples(&link, boot, 1..=3);
    assert_eq!(link.take().committed, 3);
    assert_eq!(b.logged(), 3);
    // The bridge did not hear the ack and sends 2 and 3 again, then 4.
    b.at(300).samples(&link, boot, 2..=3);
    let inbox = link.take();
    assert_eq!(inbox.committed, 3, "a resend is acked");
    assert_eq!(inbox.close, None);
    assert_eq!(b.logged(), 3, "a resend is not stored again");
    b.at(400).samples(&link, boot, [3, 4]);
    assert_eq!(link.take().committed, 4);
    assert_eq!(b.logged(), 4);
    // A new connection of the same boot is told where to go on from.
    let again = Arc::new(Link::new(99, b.device_id));
    b.engine.control(
        b.now,
        Request::Left {
            link: link.clone(),
            left: None,
        },
    );
    assert_eq!(b.open_boot(&again, 1).expect("the boot").last_seq, 4);
}

#[tokio::test]
async fn a_batch_reaches_its_job_in_commit_order_and_its_bridge_gets_one_command() {
    let mut b = Bench::new().await;
    let (link, boot) = b.connect(1);
    let job_id = b.start_job();
    let started = link.take().command.expect("a command when the job starts");
    assert_eq!((started.job_id, started.speed_m_s), (job_id, 0.0));
    b.at(1_000).samples(&link, boot, 1..=11);
    let inbox = link.take();
    assert_eq!(inbox.committed, 11);
    let command = inbox.command.expect("a command for the batch");
    // Built once, after the whole batch was fed: it carries the batch's last seq and the
    // speed the eleven samples make together.
    assert_eq!(command.job_id, job_id);
    assert_eq!(command.seq, 11);
    assert_eq!(command.speed_m_s, SPEED_M_S);
    let last_stored = b.engine.db.last_id(b.device_id).expect("the log");
    assert_eq!(b.fed(job_id), (11, last_stored), "fed up to the last entry");
    // The next batch says the same (the same speed): no command until one is due.
    b.at(1_200).samples(&link, boot, 12..=13);
    let inbox = link.take();
    assert_eq!(inbox.committed, 13);
    assert_eq!(
        inbox.command, None,
        "an unchanged command is not sent again"
    );
    assert_eq!(b.fed(job_id).0, 13);
}

#[tokio::test]
async fn the_same_command_is_sent_again_only_once_a_second_passed() {
    let mut b = Bench::new().await;
    let (link, boot) = b.connect(1);
    let job_id = b.start_job();
    b.at(1_000).samples(&link, boot, 1..=11);
    let first = link.take().command.expect("a command for the batch");
    b.tick(1_500);
    assert_eq!(link.take().command, None, "half a second after a command");
    let due = COMMAND_EVERY.as_millis() as u64;
    b.tick(1_000 + due - 1);
    assert_eq!(link.take().command, None, "just before a second passed");
    b.tick(1_000 + due);
    let again = link
        .take()
        .command
        .expect("the same command, a second later");
    assert_eq!(again, first);
    b.tick(1_000 + due + 100);
    assert_eq!(link.take().command, None, "and not at every tick after");
    // A protocol-2 bridge commands its controller itself: the tick sends it nothing.
    let (edge, _) = b.connect(2);
    b.tick(1_000 + 3 * due);
    assert_eq!(edge.take().command, None);
    assert_eq!(b.fed(job_id).0, 11);
}

#[tokio::test]
async fn a_finished_job_tells_a_protocol_1_bridge_to_stop_at_once() {
    let mut b = Bench::new().await;
    let (link, boot) = b.connect(1);
    let job_id = b.start_job();
    b.at(1_000).samples(&link, boot, 1..=11);
    let driving = link.take().command.expect("a command for the batch");
    assert_eq!(driving.speed_m_s, SPEED_M_S);
    // Finished in the same millisecond: the stop does not wait for the throttle.
    b.ask(|reply| Request::FinishJob { job_id, reply })
        .expect("the job finishes");
    let stop = link.take().command.expect("a stop command");
    assert_eq!((stop.job_id, stop.seq), (job_id, 11));
    assert!(!stop.applying);
    assert_eq!(
        (stop.rate, stop.speed_m_s, stop.flow_kg_min),
        (0.0, 0.0, 0.0)
    );
    assert_ne!(said(&stop), said(&driving));
    // Nothing runs any more: the tick sends nothing, and the job is no longer running.
    b.tick(1_000 + 2 * COMMAND_EVERY.as_millis() as u64);
    assert_eq!(link.take().command, None);
    let again = b.ask(|reply| Request::FinishJob { job_id, reply });
    assert!(matches!(again, Err(AppError::Conflict(_))), "{again:?}");
}

#[tokio::test]
async fn a_revoked_device_is_refused() {
    let mut b = Bench::new().await;
    let (link, boot) = b.connect(1);
    b.samples(&link, boot, 1..=2);
    assert_eq!(link.take().committed, 2);
    let device_id = b.device_id;
    let existed = b.ask(|reply| Request::Revoke { device_id, reply });
    assert!(existed.expect("revoked"));
    assert_eq!(
        link.take().close,
        Some(Close::Revoked),
        "its connection is closed"
    );
    // What its connection still sends is refused, and not stored.
    b.at(200).samples(&link, boot, 3..=4);
    let inbox = link.take();
    assert_eq!(inbox.close, Some(Close::Revoked));
    assert_eq!(inbox.committed, 0);
    assert_eq!(b.logged(), 2);
    // And it cannot come back.
    let again = Arc::new(Link::new(99, device_id));
    assert!(matches!(b.open_boot(&again, 1), Err(BootRefused::Revoked)));
    let unknown = b.ask(|reply| Request::Revoke {
        device_id: device_id + 100,
        reply,
    });
    assert!(!unknown.expect("answered"), "a device that never was");
}
