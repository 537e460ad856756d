//! The meter sensor in a job: measured figures per stay, off-rate stretches with their
//! cause, a stopped meter, and the metering system's T50, against a metering drive
//! modelled here (a dead time and a first-order lag after each command).

use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{
    Input, Job, JobConfig, KeyPress, Metering, OffRateCause, Sample, Warning, WarningCode,
};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SensorCounts, SensorSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::meter::{Flow, MeterDrive, MeterSpec};
use wheelgrid_core::units::{Direction, Key};

const WIDTH_M: f64 = 3.6;
const WHEEL_M: f64 = 0.62;
const ENCODER_PPR: u32 = 360;
const SPEED_M_S: f64 = 2.5;
const STEP_MS: u64 = 100;
/// The drive's true product per pulse.
const KG_PER_PULSE: f64 = 0.001;

fn implement() -> Implement {
    Implement::new(&ImplementSpec {
        working_width_m: WIDTH_M,
        wheel_diameter_m: WHEEL_M,
        sensors: vec![
            SensorSpec::wheel("encoder", ENCODER_PPR),
            SensorSpec::meter("meter"),
        ],
        primary_sensor: "encoder".into(),
        metering_delay_s: 0.0,
        sections: Vec::new(),
    })
    .expect("valid implement")
}

/// Ten-metre cells whose rate alternates 100 and 200 kg/ha along the rows.
fn config(kg_per_pulse: Option<f64>) -> JobConfig {
    config_in("kg/ha", 100.0, 200.0, kg_per_pulse)
}

/// Ten-metre cells whose rate alternates `low` and `high` `unit` along the rows.
fn config_in(unit: &str, low: f64, high: f64, kg_per_pulse: Option<f64>) -> JobConfig {
    let grid = FieldGrid::new(GridSpec {
        cell_length_m: 10.0,
        cell_width_m: WIDTH_M,
        lean_deg: 0.0,
        cells_along: 20,
        cells_across: 2,
    })
    .expect("grid");
    let cells: Vec<_> = grid
        .cells()
        .map(|c| (c, if c.m % 2 == 0 { high } else { low }))
        .collect();
    let prescription =
        Prescription::from_cells(&grid, unit, 0.0, cells, DEFAULT_MAX_RATE).expect("rates");
    let implement = implement();
    let sensors = implement.sensors().len();
    JobConfig {
        grid,
        implement,
        prescription: prescription.into(),
        corrections: vec![Default::default(); sensors],
        start_direction: Direction::Forward,
        max_rate: DEFAULT_MAX_RATE,
        metering: Metering {
            kg_per_pulse,
            ..Metering::default()
        },
        accuracy: Default::default(),
    }
}

/// The simulated metering drive (the core's own, without its wander): the flow it is
/// told, `dead_s` later, approached with time constant `lag_s`, and nothing once
/// `hopper_kg` has gone out.
struct Drive {
    drive: MeterDrive,
    /// When the hopper ran empty, the first step's end it was found empty at.
    empty_at_s: Option<f64>,
}

impl Drive {
    fn new(dead_s: f64, lag_s: f64) -> Drive {
        Drive::with_hopper(dead_s, lag_s, None)
    }

    fn with_hopper(dead_s: f64, lag_s: f64, hopper_kg: Option<f64>) -> Drive {
        let spec = MeterSpec {
            kg_per_pulse: KG_PER_PULSE,
            delay_s: dead_s,
            lag_s,
            noise: 0.0,
            hopper_kg,
            seed: 1,
        };
        Drive {
            drive: MeterDrive::new(spec).expect("a drive"),
            empty_at_s: None,
        }
    }

    fn tell(&mut self, t_s: f64, kg_s: f64) {
        self.drive
            .command((t_s * 1000.0).round() as u64, Flow::kg_per_s(kg_s));
    }

    /// Runs the drive from `t_s` for `dt_s`.
    fn run(&mut self, t_s: f64, dt_s: f64) {
        let end = t_s + dt_s;
        self.drive.advance((end * 1000.0).round() as u64);
        if self.drive.is_empty() && self.empty_at_s.is_none() {
            self.empty_at_s = Some(end);
        }
    }

    fn pulses(&self) -> u32 {
        self.drive.count().0
    }
}

/// What a drive over the field gave: the job, and the meter's pulses and the ground at
/// each sample.
struct Run {
    job: Job,
    /// `(t_s, pass, metres into the pass, meter pulses)` at every sample in a pass.
    trace: Vec<(f64, u32, f64, u32)>,
    /// `(t_s of the sample, the warning)` for every warning raised.
    warned: Vec<(f64, Warning)>,
    drive: Drive,
}

/// Drives `passes` passes of 200 m, 10 m of headland turn between them.
fn run(config: JobConfig, mut drive: Drive, passes: u32) -> Run {
    let mut job = Job::new(config);
    let metres_per_pulse = std::f64::consts::PI * WHEEL_M / f64::from(ENCODER_PPR);
    let (mut seq, mut t_s, mut ground_m) = (0u64, 0.0f64, 0.0f64);
    let mut trace = Vec::new();
    let mut warned = Vec::new();
    let feed = |job: &mut Job, input: Input, t_s: f64, warned: &mut Vec<(f64, Warning)>| {
        for event in job.feed(input) {
            if let wheelgrid_core::job::Event::Warned(w) = event {
                warned.push((t_s, w));
            }
        }
    };
    for pass in 0..passes {
        seq += 1;
        let t_ms = (t_s * 1000.0).round() as u64;
        let press = KeyPress {
            seq: Some(seq),
            t_ms,
            key: Key::PassStart,
        };
        feed(&mut job, Input::Key(press), t_s, &mut warned);
        let pass_start_m = ground_m;
        let mut ends = false;
        while !ends {
            drive.tell(t_s, job.state().flow_kg_min / 60.0);
            drive.run(t_s, STEP_MS as f64 / 1000.0);
            t_s += STEP_MS as f64 / 1000.0;
            ground_m += SPEED_M_S * STEP_MS as f64 / 1000.0;
            if ground_m - pass_start_m >= 200.0 {
                ends = true;
            }
            seq += 1;
            let counts = [(ground_m / metres_per_pulse) as u32, drive.pulses()];
            let sample = Sample {
                seq,
                t_ms: (t_s * 1000.0).round() as u64,
                counts: SensorCounts::from_slice(&counts),
            };
            feed(&mut job, Input::Sample(sample), t_s, &mut warned);
            trace.push((t_s, pass, ground_m - pass_start_m, counts[1]));
        }
        seq += 1;
        let press = KeyPress {
            seq: Some(seq),
            t_ms: (t_s * 1000.0).round() as u64,
            key: Key::PassEnd,
        };
        feed(&mut job, Input::Key(press), t_s, &mut warned);
        for _ in 0..40 {
            drive.tell(t_s, job.state().flow_kg_min / 60.0);
            drive.run(t_s, STEP_MS as f64 / 1000.0);
            t_s += STEP_MS as f64 / 1000.0;
            ground_m += 0.25;
            seq += 1;
            let counts = [(ground_m / metres_per_pulse) as u32, drive.pulses()];
            let sample = Sample {
                seq,
                t_ms: (t_s * 1000.0).round() as u64,
                counts: SensorCounts::from_slice(&counts),
            };
            feed(&mut job, Input::Sample(sample), t_s, &mut warned);
        }
    }
    job.finish();
    Run {
        job,
        trace,
        warned,
        drive,
    }
}

/// The meter's pulses when the implement was `s` metres into `pass`, between samples.
fn pulses_at(trace: &[(f64, u32, f64, u32)], pass: u32, s: f64) -> f64 {
    let points: Vec<_> = trace.iter().filter(|p| p.1 == pass).collect();
    let i = points.partition_point(|p| p.2 <= s);
    match (i.checked_sub(1).map(|j| points[j]), points.get(i)) {
        (Some(a), Some(b)) => f64::from(a.3) + f64::from(b.3 - a.3) * ((s - a.2) / (b.2 - a.2)),
        (Some(a), None) => f64::from(a.3),
        (None, Some(b)) => f64::from(b.3),
        (None, None) => 0.0,
    }
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

#[test]
fn every_stay_measures_the_pulses_the_meter_gave_in_it() {
    let run = run(config(Some(KG_PER_PULSE)), Drive::new(1.5, 0.8), 2);
    let stays = run.job.stays();
    assert_eq!(stays.len(), 40, "two passes of 20 cells");
    for stay in stays {
        let pulses = pulses_at(&run.trace, stay.pass, stay.to_m)
            - pulses_at(&run.trace, stay.pass, stay.from_m);
        let truth = pulses * KG_PER_PULSE;
        let kg = stay.measured_kg.expect("measured");
        assert!(
            (kg - truth).abs() <= (0.02 * truth).max(0.03),
            "stay {stay:?}: measured {kg} kg, the meter gave {truth} kg"
        );
        let rate = stay.measured_rate.expect("a rate");
        assert!((rate - kg / stay.area_ha).abs() < 1e-9);
    }
    let measured: f64 = stays.iter().filter_map(|s| s.measured_kg).sum();
    let state = run.job.state();
    assert!((state.measured_kg.expect("total") - measured).abs() < 1e-6);
    // The meter lags each change, so over a pass it puts out less than commanded where
    // the rate rose and more where it fell, but about the same in all.
    assert!(
        (measured / state.amount_kg - 1.0).abs() < 0.05,
        "{measured} of {}",
        state.amount_kg
    );
}

#[test]
fn a_job_in_pounds_an_acre_meters_and_records_what_the_same_job_in_kilograms_a_hectare_does() {
    use wheelgrid_core::units::{HECTARES_PER_ACRE, KG_PER_LB};
    let kg_ha = |lb_ac: f64| lb_ac * KG_PER_LB / HECTARES_PER_ACRE;
    let pounds = run(
        config_in("lb/ac", 90.0, 180.0, Some(KG_PER_PULSE)),
        Drive::new(1.5, 0.8),
        2,
    );
    let kilos = run(
        config_in("kg/ha", kg_ha(90.0), kg_ha(180.0), Some(KG_PER_PULSE)),
        Drive::new(1.5, 0.8),
        2,
    );
    let (p, k) = (pounds.job.stays(), kilos.job.stays());
    assert_eq!(p.len(), 40);
    assert_eq!(p.len(), k.len());
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0);
    for (lb, kg) in p.iter().zip(k) {
        // The rate stays as the prescription gave it, the product is in pounds.
        assert!(lb.rate == 90.0 || lb.rate == 180.0, "{lb:?}");
        assert!(
            same(lb.amount_kg, lb.rate * lb.area_ha / HECTARES_PER_ACRE),
            "{lb:?}"
        );
        assert!(
            same(lb.amount_kg * KG_PER_LB, kg.amount_kg),
            "{lb:?} {kg:?}"
        );
        // The controller was given the same flow, so the meter gave the same pulses.
        let (lb_measured, kg_measured) = (lb.measured_kg.expect("lb"), kg.measured_kg.expect("kg"));
        assert!(same(lb_measured * KG_PER_LB, kg_measured), "{lb:?} {kg:?}");
        assert!(same(
            kg_ha(lb.measured_rate.expect("a rate")),
            kg.measured_rate.expect("a rate")
        ));
    }
    let (lb_state, kg_state) = (pounds.job.state(), kilos.job.state());
    assert!(same(lb_state.amount_kg * KG_PER_LB, kg_state.amount_kg));
    // Off-rate stretches are told in the prescription's unit.
    let offs = |run: &Run| -> Vec<(f64, f64)> {
        run.warned
            .iter()
            .filter_map(|(_, w)| match w {
                Warning::OffRate(off) => Some((off.rate, off.measured_rate)),
                _ => None,
            })
            .collect()
    };
    let (lb_offs, kg_offs) = (offs(&pounds), offs(&kilos));
    assert_eq!(lb_offs.len(), kg_offs.len());
    assert!(
        !lb_offs.is_empty(),
        "the lagging meter is off after each change"
    );
    for ((lb_rate, lb_got), (kg_rate, kg_got)) in lb_offs.iter().zip(&kg_offs) {
        assert!(same(kg_ha(*lb_rate), *kg_rate) && same(kg_ha(*lb_got), *kg_got));
    }
}

#[test]
fn the_t50_of_a_dead_time_and_a_lag_is_measured_at_each_change() {
    let run = run(config(Some(KG_PER_PULSE)), Drive::new(1.5, 0.8), 2);
    let delays = run.job.measured_delays_s();
    assert!(delays.len() >= 30, "a change every cell: {delays:?}");
    let t50 = median(delays.clone());
    let truth = 1.5 + 0.8 * std::f64::consts::LN_2;
    assert!(
        (t50 - truth).abs() <= 0.25,
        "T50 {t50} s against {truth} s: {delays:?}"
    );
}

#[test]
fn a_lagging_meter_is_off_rate_by_lag_and_a_wrong_catch_test_is_off_steadily() {
    let lagging = run(config(Some(KG_PER_PULSE)), Drive::new(1.5, 0.8), 1);
    let causes: Vec<_> = lagging.job.off_rates().iter().map(|o| o.cause).collect();
    assert!(
        !causes.is_empty() && causes.iter().all(|&c| c == OffRateCause::MeterLag),
        "{causes:?}"
    );
    for off in lagging.job.off_rates() {
        assert!(off.to_m - off.from_m > 5.0, "{off:?}");
        assert!(!off.cells.is_empty());
    }
    // A catch test 20 % high: the meter seems to put out 20 % more everywhere.
    let high = run(config(Some(KG_PER_PULSE * 1.2)), Drive::new(0.2, 0.1), 1);
    let offs = high.job.off_rates();
    assert!(!offs.is_empty());
    // (Until the job has measured a T50 or two, the start of a pass is taken for lag.)
    let later = offs.iter().filter(|o| o.to_m > 15.0);
    assert!(
        later.clone().all(|o| o.cause == OffRateCause::MeterHigh),
        "{offs:?}"
    );
    let covered: f64 = later.map(|o| o.to_m - o.from_m).sum();
    assert!(covered > 150.0, "{covered} m of 200 m off: {offs:?}");
    // A true one, with a quick drive: off only just after the rate doubles or halves.
    let quick = run(config(Some(KG_PER_PULSE)), Drive::new(0.2, 0.1), 1);
    let offs = quick.job.off_rates();
    assert!(
        offs.iter().all(|o| o.cause == OffRateCause::MeterLag),
        "{offs:?}"
    );
    // And with the rate steady it is never off.
    let steady = {
        let mut config = config(Some(KG_PER_PULSE));
        let grid = config.grid.clone();
        let cells: Vec<_> = grid.cells().map(|c| (c, 150.0)).collect();
        config.prescription =
            Prescription::from_cells(&grid, "kg/ha", 0.0, cells, DEFAULT_MAX_RATE)
                .expect("rates")
                .into();
        run(config, Drive::new(1.5, 0.8), 2)
    };
    let offs: Vec<_> = steady
        .job
        .off_rates()
        .iter()
        .filter(|o| o.from_m > 20.0)
        .collect();
    assert!(offs.is_empty(), "{offs:?}");
}

#[test]
fn a_hopper_running_empty_is_meter_stopped_within_a_second_and_clears_at_the_headland() {
    // About half way down the first pass.
    let drive = Drive::with_hopper(1.5, 0.8, Some(3.5));
    let run = run(config(Some(KG_PER_PULSE)), drive, 2);
    let empty = run.drive.empty_at_s.expect("the hopper ran empty");
    let (raised_s, warning) = run
        .warned
        .iter()
        .find(|(_, w)| matches!(w, Warning::OffRate(o) if o.cause == OffRateCause::MeterStopped))
        .expect("meter_stopped");
    // The meter's last pulse came a little before the hopper emptied (found at the end
    // of a step); a sample a second after it raised the warning.
    assert!(
        raised_s - empty <= 1.0 + STEP_MS as f64 / 1000.0 && *raised_s > empty - 0.1,
        "empty at {empty} s, raised at {raised_s} s"
    );
    let Warning::OffRate(off) = warning else {
        unreachable!()
    };
    assert_eq!(off.pass, 0);
    assert!(off.rate > 0.0 && off.measured_rate == 0.0);
    // The stretch grew to the end of the pass, and the warning no longer stands.
    let summary = run
        .job
        .state()
        .warnings
        .into_iter()
        .find(|w| w.code == WarningCode::OffRate)
        .expect("summary");
    assert!(!summary.active);
    let stopped: Vec<_> = run
        .job
        .off_rates()
        .iter()
        .filter(|o| o.cause == OffRateCause::MeterStopped)
        .collect();
    assert_eq!(stopped.len(), 2, "once a pass: {stopped:?}");
    assert!(stopped[0].to_m > 195.0, "{:?}", stopped[0]);
}

#[test]
fn without_a_catch_test_nothing_is_measured() {
    let run = run(config(None), Drive::new(1.5, 0.8), 1);
    assert!(
        run.job
            .stays()
            .iter()
            .all(|s| s.measured_kg.is_none() && s.measured_rate.is_none())
    );
    let state = run.job.state();
    assert!(state.measured_kg.is_none() && state.measured_rate.is_none());
    assert!(run.job.off_rates().is_empty() && run.job.measured_delays_s().is_empty());
    let json = serde_json::to_value(run.job.stays()[0]).expect("json");
    assert!(json.get("measured_kg").is_none(), "{json}");
}

#[test]
fn a_meter_has_its_own_plausibility_bound() {
    let mut job = Job::new(config(Some(KG_PER_PULSE)));
    let sample = |seq, t_ms, meter| {
        Input::Sample(Sample {
            seq,
            t_ms,
            counts: SensorCounts::from_slice(&[0, meter]),
        })
    };
    job.feed(sample(1, 0, 0));
    // 400 pulses in 0.1 s is 4,000 a second: within the default 5,000.
    assert!(job.feed(sample(2, 100, 400)).is_empty());
    let events = job.feed(sample(3, 200, 400 + 600));
    let Some(wheelgrid_core::job::Event::Warned(Warning::ImplausibleCount {
        sensor,
        pulses_per_s,
        speed_m_s,
        ..
    })) = events.first()
    else {
        panic!("{events:?}");
    };
    assert_eq!(sensor, "meter");
    assert_eq!(*pulses_per_s, Some(6_000.0));
    assert!(speed_m_s.is_nan());
}
