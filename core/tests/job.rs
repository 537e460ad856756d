//! The job state machine, driven by the simulated tractor and by hand-made inputs.

use proptest::prelude::*;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{
    Event, Input, Job, JobConfig, KeyPress, Phase, Sample, Stay, Warning, WarningCode, flow_kg_min,
};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SensorCounts, SensorSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::{Drive, Simulator};
use wheelgrid_core::units::{CellIndex, Direction, Key};

const TOL: f64 = 1e-9;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn grid(l1: f64, l2: f64, along: u32, across: u32) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: l1,
        cell_width_m: l2,
        lean_deg: 0.0,
        cells_along: along,
        cells_across: across,
    })
    .expect("valid grid")
}

fn implement(width: f64, sensors: &[(&str, u32)], primary: &str) -> Implement {
    Implement::new(&ImplementSpec {
        metering_delay_s: 0.0,
        sections: Vec::new(),
        working_width_m: width,
        wheel_diameter_m: 0.62,
        sensors: sensors
            .iter()
            .map(|&(name, p)| SensorSpec::wheel(name, p))
            .collect(),
        primary_sensor: primary.into(),
    })
    .expect("valid implement")
}

/// Both of the study's sensors, positioning by the 360-line encoder.
fn paper_implement(width: f64) -> Implement {
    implement(width, &[("encoder", 360), ("proximity", 30)], "encoder")
}

fn config(
    grid: FieldGrid,
    implement: Implement,
    correction: Correction,
    start: Direction,
) -> JobConfig {
    let prescription = checkerboard(&grid);
    let sensors = implement.sensors().len();
    JobConfig {
        grid,
        implement,
        prescription: prescription.into(),
        corrections: vec![correction; sensors],
        start_direction: start,
        max_rate: DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy: Default::default(),
    }
}

/// A prescription whose rate names the cell: `100 m + n`, so every stay says which cell
/// it was given the rate of.
fn checkerboard(grid: &FieldGrid) -> Prescription {
    let cells = grid
        .cells()
        .map(|c| (c, f64::from(100 * c.m + c.n)))
        .collect::<Vec<_>>();
    Prescription::from_cells(grid, "kg/ha", 0.0, cells, DEFAULT_MAX_RATE)
        .expect("valid prescription")
}

fn drive_inputs(sim_implement: &Implement, drive: Drive) -> Vec<Input> {
    Simulator::new(sim_implement, drive)
        .map(|s| s.input())
        .collect()
}

fn events_of(job: &mut Job, inputs: &[Input]) -> Vec<Event> {
    inputs.iter().flat_map(|&i| job.feed(i)).collect()
}

fn sample(seq: u64, t_ms: u64, counts: &[u32]) -> Input {
    Input::Sample(Sample {
        seq,
        t_ms,
        counts: SensorCounts::from_slice(counts),
    })
}

fn key(seq: u64, t_ms: u64, key: Key) -> Input {
    Input::Key(KeyPress {
        seq: Some(seq),
        t_ms,
        key,
    })
}

/// The slip of a drive with no variation is exactly corrected by the scale `1 + slip`.
fn exact(slip: f64) -> Correction {
    Correction::Scale(1.0 + slip)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Forward then reverse passes enter every cell of their column exactly once, in order.
    #[test]
    fn passes_enter_every_cell_of_their_column_once_in_order(
        l1 in 10.0f64..60.0,
        along in 1u32..8,
        passes in 1u32..5,
        speed in 0.8f64..5.0,
        slip in -0.05f64..0.08,
        reverse_first: bool,
        seed: u64,
    ) {
        let g = grid(l1, 3.6, along, passes);
        let imp = paper_implement(3.6);
        let start = if reverse_first { Direction::Reverse } else { Direction::Forward };
        // The driver presses pass_end half a metre short of the headland.
        let drive = Drive {
            passes,
            pass_length_m: g.row_length_m() - 0.5,
            speed_m_s: speed,
            slip,
            slip_variation: 0.0,
            seed,
            ..Drive::default()
        };
        let job = Job::replay(config(g, imp.clone(), exact(slip), start), drive_inputs(&imp, drive));
        let mut direction = start;
        for pass in 0..passes {
            let cells: Vec<(u32, u32)> = job.stays().iter().filter(|s| s.pass == pass).map(|s| (s.m, s.n)).collect();
            let mut expected: Vec<(u32, u32)> = (1..=along).map(|m| (m, pass + 1)).collect();
            if direction == Direction::Reverse {
                expected.reverse();
            }
            prop_assert_eq!(cells, expected, "pass {} {:?}", pass, direction);
            direction = direction.flipped();
        }
        prop_assert!(job.state().warnings.is_empty(), "{:?}", job.state().warnings);
    }

    /// A counter wrapping through 2^32 changes no distance: the same drive started just
    /// below the wrap gives the same record as one started at 0.
    #[test]
    fn wrapping_counters_change_no_distance(below_wrap in 0u32..20_000, seed: u64) {
        let g = grid(40.0, 3.6, 7, 2);
        let imp = paper_implement(3.6);
        let drive = Drive { passes: 2, pass_length_m: 270.0, seed, ..Drive::default() };
        let wrapping = Drive { start_counts: [u32::MAX - below_wrap, u32::MAX - below_wrap / 7, 0, 0], ..drive.clone() };
        let c = config(g, imp.clone(), exact(0.038), Direction::Forward);
        let plain = Job::replay(c.clone(), drive_inputs(&imp, drive));
        let wrapped = Job::replay(c, drive_inputs(&imp, wrapping));
        prop_assert_eq!(plain.stays(), wrapped.stays());
        prop_assert_eq!(plain.state(), wrapped.state());
    }
}

#[test]
fn stays_split_exactly_at_cell_boundaries_and_carry_the_cells_rate() {
    let g = grid(40.0, 3.6, 3, 1);
    let imp = paper_implement(3.6);
    let drive = Drive {
        passes: 1,
        pass_length_m: 119.0,
        slip: 0.0,
        slip_variation: 0.0,
        ..Drive::default()
    };
    let job = Job::replay(
        config(g, imp.clone(), Correction::NONE, Direction::Forward),
        drive_inputs(&imp, drive),
    );
    let stays = job.stays();
    assert_eq!(stays.len(), 3);
    assert!(close(stays[0].from_m, 0.0, TOL) && close(stays[0].to_m, 40.0, TOL));
    assert!(close(stays[1].from_m, 40.0, TOL) && close(stays[1].to_m, 80.0, TOL));
    // The last stay ends where pass_end was pressed, to within one encoder pulse.
    let pulse = std::f64::consts::PI * 0.62 / 360.0;
    assert!(close(stays[2].to_m, 119.0, pulse), "{}", stays[2].to_m);
    assert_eq!(
        stays.iter().map(|s| s.rate).collect::<Vec<_>>(),
        vec![101.0, 201.0, 301.0]
    );
    // Area and amount: 40 m x 3.6 m is 0.0144 ha, at 101 kg/ha 1.4544 kg (the example field of docs/api.md).
    assert!(close(stays[0].area_ha, 0.0144, TOL));
    assert!(close(stays[0].amount_kg, 101.0 * 0.0144, TOL));
}

#[test]
fn office_keys_drive_the_phases_and_the_pass_count() {
    // One sensor of 100 pulses a revolution: 1 pulse = pi * 0.62 / 100 m.
    let g = grid(40.0, 3.6, 7, 10);
    let imp = implement(3.6, &[("encoder", 100)], "encoder");
    let mpp = std::f64::consts::PI * 0.62 / 100.0;
    let pulses_for = |m: f64| (m / mpp).round() as u32;
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    assert_eq!(job.state().phase, Phase::Waiting);
    assert!(!job.state().applying);

    job.feed(sample(1, 0, &[0]));
    let events = job.feed(key(2, 0, Key::PassStart));
    assert!(events.contains(&Event::PassStarted {
        pass: 0,
        direction: Direction::Forward
    }));
    assert!(events.contains(&Event::CellEntered {
        cell: CellIndex { m: 1, n: 1 },
        rate: 101.0
    }));
    assert!(job.state().applying);

    // 50 m on, cell 2.
    job.feed(sample(3, 20_000, &[pulses_for(50.0)]));
    assert_eq!((job.state().m, job.state().n), (Some(2), Some(1)));

    // Pause: nothing applied, distance keeps counting.
    job.feed(key(4, 20_000, Key::Pause));
    job.feed(sample(5, 30_000, &[pulses_for(90.0)]));
    let state = job.state();
    assert_eq!(state.phase, Phase::Paused);
    assert!(!state.applying);
    assert_eq!(state.rate, 0.0);
    assert!(close(state.distance_m, 90.0, mpp));
    let events = job.feed(key(6, 30_000, Key::Resume));
    assert!(events.contains(&Event::CellEntered {
        cell: CellIndex { m: 3, n: 1 },
        rate: 301.0
    }));

    // pass_end: L rises, F flips, the turn counts towards no pass.
    job.feed(sample(7, 40_000, &[pulses_for(100.0)]));
    let events = job.feed(key(8, 40_000, Key::PassEnd));
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::PassEnded { pass: 0, .. }))
    );
    job.feed(sample(9, 50_000, &[pulses_for(115.0)]));
    let state = job.state();
    assert_eq!(
        (state.phase, state.pass, state.direction),
        (Phase::Turning, 1, Direction::Reverse)
    );
    assert_eq!(state.distance_m, 0.0);
    assert!(!state.applying);

    // The reverse pass starts in the far cell of column 2, from 0.
    job.feed(key(10, 50_000, Key::PassStart));
    assert_eq!((job.state().m, job.state().n), (Some(7), Some(2)));
    job.feed(sample(11, 60_000, &[pulses_for(115.0 + 41.0)]));
    assert_eq!(job.state().m, Some(6));
    assert!(close(job.state().distance_m, 41.0, 2.0 * mpp));

    // The record: pass 0 worked 0..50 and 90..100 (the pause left 50..90 out).
    let pass0: Vec<(u32, f64, f64)> = job
        .stays()
        .iter()
        .filter(|s| s.pass == 0)
        .map(|s| (s.m, s.from_m, s.to_m))
        .collect();
    assert_eq!(pass0.len(), 3);
    assert_eq!((pass0[0].0, pass0[1].0, pass0[2].0), (1, 2, 3));
    assert!(close(pass0[1].1, 40.0, TOL) && close(pass0[1].2, 50.0, mpp));
    assert!(close(pass0[2].1, 90.0, mpp) && close(pass0[2].2, 100.0, mpp));
}

#[test]
fn keys_out_of_place_are_ignored_with_a_warning() {
    let g = grid(40.0, 3.6, 7, 10);
    let imp = implement(3.6, &[("encoder", 100)], "encoder");
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    let cases = [
        (Key::PassEnd, "not in a pass"),
        (Key::Pause, "not applying"),
        (Key::Resume, "not paused"),
    ];
    for (seq, (k, reason)) in cases.into_iter().enumerate() {
        let events = job.feed(key(seq as u64 + 1, 0, k));
        assert!(
            matches!(&events[..], [Event::Warned(Warning::KeyIgnored { key, reason: r })] if *key == k && r.contains(reason)),
            "{k}: {events:?}"
        );
    }
    job.feed(key(4, 0, Key::PassStart));
    let events = job.feed(key(5, 0, Key::PassStart));
    assert!(matches!(
        &events[..],
        [Event::Warned(Warning::KeyIgnored {
            key: Key::PassStart,
            ..
        })]
    ));
    // Nothing moved: still pass 0.
    assert_eq!(job.state().pass, 0);
    assert_eq!(job.state().warnings.len(), 1);
    assert_eq!(job.state().warnings[0].count, 4);
}

#[test]
fn outside_the_field_nothing_is_applied_and_the_operator_is_warned() {
    // Two columns of 3.6 m: the third pass is outside across; each pass overruns the far edge.
    let g = grid(40.0, 3.6, 2, 2);
    let imp = paper_implement(3.6);
    let drive = Drive {
        passes: 3,
        pass_length_m: 95.0,
        slip: 0.0,
        slip_variation: 0.0,
        ..Drive::default()
    };
    let mut job = Job::new(config(g, imp.clone(), Correction::NONE, Direction::Forward));
    let events = events_of(&mut job, &drive_inputs(&imp, drive));
    let outside: Vec<(u32, i64, i64)> = events
        .iter()
        .filter_map(|e| match e {
            Event::Warned(Warning::OutsideField { pass, m, n }) => Some((*pass, *m, *n)),
            _ => None,
        })
        .collect();
    // Pass 0 runs off the far edge (m = 3), pass 1 off the start edge (m = 0), pass 2 is
    // outside from its first metre (n = 3).
    assert_eq!(outside, vec![(0, 3, 1), (1, 0, 2), (2, 1, 3)]);
    // Stays stop at the edge: 80 m per pass, none on pass 2.
    for pass in 0..2 {
        let worked: f64 = job
            .stays()
            .iter()
            .filter(|s| s.pass == pass)
            .map(|s| s.to_m - s.from_m)
            .sum();
        assert!(close(worked, 80.0, TOL), "pass {pass}: {worked}");
    }
    assert!(job.stays().iter().all(|s| s.pass < 2));
    // While outside, the command says not applying.
    let mut job = Job::new(config(
        grid(40.0, 3.6, 2, 2),
        imp.clone(),
        Correction::NONE,
        Direction::Forward,
    ));
    let inputs = drive_inputs(
        &imp,
        Drive {
            passes: 1,
            pass_length_m: 95.0,
            slip: 0.0,
            slip_variation: 0.0,
            ..Drive::default()
        },
    );
    for i in &inputs[..inputs.len() - 15] {
        job.feed(*i);
    }
    let state = job.state();
    assert!(!state.applying && state.rate == 0.0 && state.m.is_none());
    assert!(
        state
            .warnings
            .iter()
            .any(|w| w.code == "outside_field" && w.active)
    );
}

#[test]
fn an_implausible_count_is_rejected_without_losing_distance() {
    let g = grid(40.0, 3.6, 7, 10);
    let imp = implement(3.6, &[("encoder", 100)], "encoder");
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    let mpp = std::f64::consts::PI * 0.62 / 100.0;
    job.feed(sample(1, 0, &[1000]));
    job.feed(key(2, 0, Key::PassStart));
    job.feed(sample(3, 100, &[1010]));
    // A glitch: 100,000 pulses in 0.1 s.
    let events = job.feed(sample(4, 200, &[101_010]));
    assert!(
        matches!(
            &events[..],
            [Event::Warned(Warning::ImplausibleCount { seq: 4, .. })]
        ),
        "{events:?}"
    );
    assert!(close(job.state().distance_m, 10.0 * mpp, TOL));
    // The next good reading is measured from the last accepted one.
    job.feed(sample(5, 300, &[1020]));
    assert!(close(job.state().distance_m, 20.0 * mpp, TOL));
}

#[test]
fn seq_gaps_warn_and_repeats_are_not_counted_twice() {
    let g = grid(40.0, 3.6, 7, 10);
    let imp = implement(3.6, &[("encoder", 100)], "encoder");
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    job.feed(sample(1, 0, &[0]));
    job.feed(key(2, 0, Key::PassStart));
    job.feed(sample(3, 1000, &[100]));
    let before = job.state();
    // The same messages again (a bridge resending after a reconnect) change nothing.
    assert!(job.feed(key(2, 0, Key::PassStart)).is_empty());
    assert!(job.feed(sample(3, 1000, &[100])).is_empty());
    assert_eq!(job.state(), before);
    let events = job.feed(sample(7, 2000, &[200]));
    assert!(events.contains(&Event::Warned(Warning::SeqGap { after: 3, next: 7 })));
}

#[test]
fn a_bridge_reboot_starts_a_new_epoch_without_negative_distance() {
    let g = grid(40.0, 3.6, 7, 10);
    let imp = implement(3.6, &[("encoder", 100)], "encoder");
    let mpp = std::f64::consts::PI * 0.62 / 100.0;
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    job.feed(sample(1, 50_000, &[70_000]));
    job.feed(key(2, 50_000, Key::PassStart));
    job.feed(sample(3, 51_000, &[70_100]));
    // Power cut: counts and seq restart. The first reading after boot counts from 0.
    job.feed(Input::Boot);
    job.feed(sample(1, 1000, &[50]));
    job.feed(sample(2, 2000, &[150]));
    assert!(close(job.state().distance_m, 250.0 * mpp, TOL));
    assert!(
        job.state().warnings.is_empty(),
        "{:?}",
        job.state().warnings
    );
}

#[test]
fn sensors_that_disagree_by_more_than_two_percent_over_20_m_warn() {
    let g = grid(40.0, 3.6, 7, 1);
    // The bridge's proximity disc really has 31 pins, but the implement says 30: that
    // sensor reads 3.3 % long.
    let real = paper_implement(3.6);
    let sim_imp = implement(3.6, &[("encoder", 360), ("proximity", 31)], "encoder");
    let drive = Drive {
        passes: 1,
        pass_length_m: 200.0,
        slip_variation: 0.0,
        ..Drive::default()
    };
    let mut job = Job::new(config(
        g.clone(),
        real.clone(),
        Correction::NONE,
        Direction::Forward,
    ));
    let events = events_of(&mut job, &drive_inputs(&sim_imp, drive.clone()));
    let raised = events
        .iter()
        .position(|e| matches!(e, Event::Warned(Warning::SensorDisagreement { .. })));
    let raised = raised.expect("a disagreement warning");
    if let Event::Warned(Warning::SensorDisagreement { sensor, difference }) = &events[raised] {
        assert_eq!(sensor, "proximity");
        assert!(close(*difference, 31.0 / 30.0 - 1.0, 0.003), "{difference}");
    }
    // With the right pin count the two agree all the way.
    let mut job = Job::new(config(
        g,
        real.clone(),
        Correction::NONE,
        Direction::Forward,
    ));
    let events = events_of(&mut job, &drive_inputs(&real, drive));
    // (The pass ends short of the row, which the pass check says; not this test's matter.)
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, Event::Warned(w) if w.code() != "pass_length")),
        "{events:?}"
    );
}

#[test]
fn speed_and_flow_follow_the_method() {
    let g = grid(40.0, 3.6, 7, 1);
    let imp = paper_implement(3.6);
    let drive = Drive {
        passes: 1,
        speed_m_s: 2.7,
        speed_variation: 0.0,
        slip: 0.0,
        slip_variation: 0.0,
        ..Drive::default()
    };
    let inputs = drive_inputs(&imp, drive);
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    for i in &inputs[..600] {
        job.feed(*i);
    }
    let state = job.state();
    assert!(close(state.speed_m_s, 2.7, 0.02), "{}", state.speed_m_s);
    // rate (kg/ha) * d (m) * speed (m/s) * 60 / 10000.
    assert!(close(
        state.flow_kg_min,
        state.rate * 3.6 * state.speed_m_s * 60.0 / 10_000.0,
        TOL
    ));
    assert!(close(
        flow_kg_min(180.0, 3.6, 2.71),
        180.0 * 3.6 * 2.71 * 0.006,
        TOL
    ));
}

#[test]
fn recomputing_from_the_log_is_deterministic_and_follows_the_correction() {
    let g = grid(40.0, 3.6, 7, 3);
    let imp = paper_implement(3.6);
    let inputs = drive_inputs(
        &imp,
        Drive {
            passes: 3,
            pass_length_m: 275.0,
            seed: 9,
            ..Drive::default()
        },
    );
    let c = config(g, imp, Correction::Coefficient(0.038), Direction::Forward);
    let a = Job::replay(c.clone(), inputs.iter().copied());
    let b = Job::replay(c.clone(), inputs.iter().copied());
    assert_eq!(a.stays(), b.stays());
    let other = Job::replay(
        JobConfig {
            corrections: vec![Correction::NONE; 2],
            ..c
        },
        inputs,
    );
    assert_ne!(a.stays(), other.stays());
    // Uncorrected, the wheel reads 3.8 % long: 275 m of ground look like 285 m, past the
    // 280 m row, so the uncorrected job thinks it left the field and the corrected does not.
    let outside = |job: &Job| {
        job.state()
            .warnings
            .iter()
            .any(|w| w.code == "outside_field")
    };
    assert!(!outside(&a));
    assert!(outside(&other));
    let total = |stays: &[Stay]| stays.iter().map(|s| s.to_m - s.from_m).sum::<f64>();
    assert!(
        close(total(a.stays()), 3.0 * 275.0, 3.0 * 0.5),
        "{}",
        total(a.stays())
    );
}

#[test]
fn finishing_closes_the_open_stay_and_stops_reading() {
    let g = grid(40.0, 3.6, 7, 1);
    let imp = paper_implement(3.6);
    let inputs = drive_inputs(
        &imp,
        Drive {
            passes: 1,
            ..Drive::default()
        },
    );
    let mut job = Job::new(config(g, imp, Correction::NONE, Direction::Forward));
    for i in &inputs[..200] {
        job.feed(*i);
    }
    let open_before = job.stays().len();
    let events = job.finish();
    assert!(matches!(events.first(), Some(Event::StayClosed(_))));
    assert_eq!(job.stays().len(), open_before + 1);
    assert_eq!(job.phase(), Phase::Finished);
    assert!(job.feed(inputs[200]).is_empty());
}

#[test]
fn marker_records_every_sensors_raw_distance() {
    let g = grid(40.0, 3.6, 7, 1);
    let imp = paper_implement(3.6);
    let mut job = Job::new(config(
        g,
        imp,
        Correction::Coefficient(0.04),
        Direction::Forward,
    ));
    job.feed(sample(1, 0, &[0, 0]));
    job.feed(sample(2, 10_000, &[3600, 300]));
    let events = job.feed(key(3, 10_000, Key::Marker));
    let rev = std::f64::consts::PI * 0.62;
    match &events[..] {
        [Event::Marker { raw_m }] => {
            // Ten revolutions on both sensors, raw: the correction is not applied to markers.
            assert_eq!(raw_m.len(), 2);
            assert!(
                close(raw_m[0], 10.0 * rev, TOL) && close(raw_m[1], 10.0 * rev, TOL),
                "{raw_m:?}"
            );
        }
        other => panic!("expected one marker event, got {other:?}"),
    }
}

/// A job on a one-column field of 40 m cells whose cell `m` has the rate `rates[m - 1]`
/// (checked without a ceiling, as a stored prescription is re-read), metering at most
/// `max_rate`, with the study's sensors on a 3.6 m implement.
fn ceiling_job(rates: &[f64], max_rate: f64) -> (Job, Implement) {
    let g = grid(40.0, 3.6, rates.len() as u32, 1);
    let cells = rates.iter().enumerate().map(|(i, &rate)| {
        (
            CellIndex {
                m: i as u32 + 1,
                n: 1,
            },
            rate,
        )
    });
    let prescription =
        Prescription::from_cells(&g, "kg/ha", 0.0, cells, f64::INFINITY).expect("finite rates");
    let imp = paper_implement(3.6);
    let config = JobConfig {
        prescription: prescription.into(),
        max_rate,
        ..config(g, imp.clone(), Correction::NONE, Direction::Forward)
    };
    (Job::new(config), imp)
}

/// One forward pass of `length_m` with no slip and a steady speed.
fn steady_pass(imp: &Implement, length_m: f64) -> Vec<Input> {
    drive_inputs(
        imp,
        Drive {
            passes: 1,
            pass_length_m: length_m,
            slip: 0.0,
            slip_variation: 0.0,
            speed_variation: 0.0,
            ..Drive::default()
        },
    )
}

fn refused_of(events: &[Event]) -> Vec<(u32, u32, u32, f64)> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Warned(Warning::RateRefused { pass, m, n, rate }) => {
                Some((*pass, *m, *n, *rate))
            }
            _ => None,
        })
        .collect()
}

fn cleared_refused(events: &[Event]) -> usize {
    events
        .iter()
        .filter(|e| {
            matches!(
                e,
                Event::Cleared {
                    code: WarningCode::RateRefused
                }
            )
        })
        .count()
}

#[test]
fn a_cell_above_the_ceiling_is_not_applied_and_warns_once_per_entering() {
    let (mut job, imp) = ceiling_job(&[101.0, 9000.0, 301.0], DEFAULT_MAX_RATE);
    let mut events = Vec::new();
    let mut checked_inside = false;
    for input in steady_pass(&imp, 119.0) {
        events.extend(job.feed(input));
        let state = job.state();
        if (45.0..75.0).contains(&state.distance_m) {
            // In the refused cell: tracked as the current cell, applying nothing.
            assert_eq!((state.m, state.n), (Some(2), Some(1)));
            assert!(!state.applying);
            assert_eq!((state.rate, state.flow_kg_min), (0.0, 0.0));
            let summary = state.warnings.iter().find(|w| w.code == "rate_refused");
            let summary = summary.expect("a standing rate_refused warning");
            assert!(summary.active && summary.count == 1, "{summary:?}");
            checked_inside = true;
        }
    }
    assert!(checked_inside);
    // Raised once, though hundreds of samples fell in the cell, and cleared on entering
    // the good cell after it.
    assert_eq!(refused_of(&events), [(0, 2, 1, 9000.0)]);
    assert_eq!(cleared_refused(&events), 1);
    let cleared_at = events
        .iter()
        .position(|e| {
            matches!(
                e,
                Event::Cleared {
                    code: WarningCode::RateRefused
                }
            )
        })
        .expect("cleared");
    assert!(matches!(
        events[cleared_at + 1],
        Event::CellEntered {
            cell: CellIndex { m: 3, n: 1 },
            rate: 301.0
        }
    ));
    assert!(!events.iter().any(|e| matches!(
        e,
        Event::CellEntered {
            cell: CellIndex { m: 2, .. },
            ..
        }
    )));
    let commanded: Vec<f64> = events
        .iter()
        .filter_map(|e| match e {
            Event::RateChanged { rate } => Some(*rate),
            _ => None,
        })
        .collect();
    assert_eq!(commanded, [101.0, 0.0, 301.0, 0.0]);
    // The record leaves the refused cell out, and the next cell starts at its boundary.
    let stays: Vec<(u32, f64, f64)> = job
        .stays()
        .iter()
        .map(|s| (s.m, s.from_m, s.rate))
        .collect();
    assert_eq!(stays.len(), 2, "{stays:?}");
    assert_eq!((stays[0].0, stays[0].2), (1, 101.0));
    assert_eq!((stays[1].0, stays[1].2), (3, 301.0));
    assert!(close(stays[1].1, 80.0, TOL), "{}", stays[1].1);
    let state = job.state();
    let recorded: f64 = job.stays().iter().map(|s| s.area_ha).sum();
    assert!(close(state.area_ha, recorded, TOL));
    assert!(state.area_ha < 80.0 * 3.6 / 10_000.0);
    assert!(
        !state.warnings.iter().any(|w| w.active),
        "{:?}",
        state.warnings
    );
}

#[test]
fn a_refused_warning_clears_when_the_pass_ends_in_the_cell() {
    let (mut job, imp) = ceiling_job(&[101.0, 9000.0], DEFAULT_MAX_RATE);
    let inputs = steady_pass(&imp, 60.0);
    let events = events_of(&mut job, &inputs);
    assert_eq!(refused_of(&events), [(0, 2, 1, 9000.0)]);
    let cleared = events.iter().position(|e| {
        matches!(
            e,
            Event::Cleared {
                code: WarningCode::RateRefused
            }
        )
    });
    let ended = events
        .iter()
        .position(|e| matches!(e, Event::PassEnded { .. }));
    assert!(cleared.is_some() && cleared < ended, "{events:?}");
    let state = job.state();
    assert!(state.warnings.iter().all(|w| !w.active));
    assert_eq!(job.stays().iter().map(|s| s.m).collect::<Vec<_>>(), [1]);
}

#[test]
fn refused_cells_in_a_row_raise_one_warning_each() {
    let (mut job, imp) = ceiling_job(&[9000.0, 1e308, 101.0], DEFAULT_MAX_RATE);
    let events = events_of(&mut job, &steady_pass(&imp, 119.0));
    assert_eq!(refused_of(&events), [(0, 1, 1, 9000.0), (0, 2, 1, 1e308)]);
    // One clear, on entering cell 3: the warning stood through both refused cells.
    assert_eq!(cleared_refused(&events), 1);
    let summary = job.state().warnings;
    assert_eq!(summary.len(), 1);
    assert_eq!(summary[0].count, 2);
    let stays = job.stays();
    assert_eq!(stays.len(), 1);
    assert_eq!(stays[0].m, 3);
    assert!(close(stays[0].from_m, 80.0, TOL));
}

#[test]
fn leaving_the_field_from_a_refused_cell_clears_the_warning() {
    let (mut job, imp) = ceiling_job(&[101.0, 9000.0], DEFAULT_MAX_RATE);
    let events = events_of(&mut job, &steady_pass(&imp, 95.0));
    let order: Vec<&str> = events
        .iter()
        .filter_map(|e| match e {
            Event::Warned(w) => Some(w.code().as_str()),
            Event::Cleared { code } => Some(code.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(
        order,
        [
            "rate_refused",
            "rate_refused",
            "outside_field",
            "outside_field",
            // The pass runs past the row's end: the pass check says so at pass_end.
            "pass_length"
        ]
    );
    let cleared = events.iter().position(|e| {
        matches!(
            e,
            Event::Cleared {
                code: WarningCode::RateRefused
            }
        )
    });
    let outside = events
        .iter()
        .position(|e| matches!(e, Event::Warned(Warning::OutsideField { .. })));
    assert!(cleared < outside, "{events:?}");
}

#[test]
fn the_ceiling_is_the_jobs_own_and_inclusive() {
    // `(ceiling, the rate recorded in cell 2 or None when refused)`.
    let cases = [
        (9000.0, Some(9000.0)),
        (f64::INFINITY, Some(9000.0)),
        (8999.99, None),
        (DEFAULT_MAX_RATE, None),
    ];
    for (max_rate, expected) in cases {
        let (mut job, imp) = ceiling_job(&[101.0, 9000.0, 301.0], max_rate);
        let events = events_of(&mut job, &steady_pass(&imp, 119.0));
        let in_cell_2 = job.stays().iter().find(|s| s.m == 2).map(|s| s.rate);
        assert_eq!(in_cell_2, expected, "ceiling {max_rate}");
        assert_eq!(refused_of(&events).is_empty(), expected.is_some());
    }
}

#[test]
fn an_unusable_correction_never_reaches_the_state_or_the_record_as_a_non_finite_number() {
    // A scale of 0 makes every corrected distance infinite or not a number.
    let g = grid(40.0, 3.6, 3, 1);
    let imp = paper_implement(3.6);
    let mut job = Job::new(config(
        g,
        imp.clone(),
        Correction::Scale(0.0),
        Direction::Forward,
    ));
    for input in steady_pass(&imp, 119.0) {
        job.feed(input);
        let state = job.state();
        assert_finite(&state);
        assert!(!state.applying && state.rate == 0.0, "{state:?}");
    }
    assert!(job.stays().is_empty(), "{:?}", job.stays());
}

#[test]
fn a_refused_rate_serialises_as_json_without_nan() {
    let cases = [
        (f64::NAN, serde_json::Value::Null),
        (f64::INFINITY, serde_json::Value::Null),
        (9000.0, serde_json::json!(9000.0)),
    ];
    for (rate, expected) in cases {
        let warning = Warning::RateRefused {
            pass: 3,
            m: 2,
            n: 4,
            rate,
        };
        assert_eq!(warning.code(), "rate_refused");
        let text = serde_json::to_string(&warning).expect("serialises");
        assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
        let value: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        assert_eq!(
            value,
            serde_json::json!({"code": "rate_refused", "pass": 3, "m": 2, "n": 4, "rate": expected})
        );
    }
    let implausible = Warning::ImplausibleCount {
        sensor: "encoder".into(),
        seq: 4,
        speed_m_s: f64::INFINITY,
        pulses_per_s: None,
    };
    let value = serde_json::to_value(&implausible).expect("serialises");
    assert_eq!(value["speed_m_s"], serde_json::Value::Null);
}

/// Every number of a state is finite, and the rate is 0 unless applying.
fn assert_finite(state: &wheelgrid_core::job::JobState) {
    let figures = [
        ("raw_distance_m", state.raw_distance_m),
        ("distance_m", state.distance_m),
        ("rate", state.rate),
        ("speed_m_s", state.speed_m_s),
        ("flow_kg_min", state.flow_kg_min),
        ("area_ha", state.area_ha),
        ("amount_kg", state.amount_kg),
    ];
    for (name, x) in figures {
        assert!(x.is_finite(), "{name} = {x} in {state:?}");
    }
    assert!(state.applying || state.rate == 0.0, "{state:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Whatever rates a prescription checked without a ceiling holds, up to `f64::MAX`,
    /// and whatever the job's ceiling, no number of the state is ever non-finite, nothing
    /// above the ceiling is commanded or recorded, and every stay is finite.
    #[test]
    fn no_rate_a_prescription_holds_makes_the_job_answer_a_non_finite_number(
        along in 1u32..6,
        across in 1u32..3,
        rates in prop::collection::vec(
            prop_oneof![
                0.0f64..6000.0,
                Just(DEFAULT_MAX_RATE),
                1e15f64..1e20,
                1e300f64..f64::MAX,
                Just(f64::MAX),
            ],
            25,
        ),
        default_rate in prop_oneof![0.0f64..200.0, Just(f64::MAX)],
        max_rate in prop_oneof![
            Just(DEFAULT_MAX_RATE),
            0.0f64..10_000.0,
            Just(f64::INFINITY),
            Just(f64::MAX),
        ],
        overrun in 0.0f64..30.0,
        seed: u64,
    ) {
        let g = grid(40.0, 3.6, along, across);
        let cells: Vec<_> = g.cells().zip(&rates).map(|(c, &r)| (c, r)).collect();
        let prescription = Prescription::from_cells(&g, "kg/ha", default_rate, cells, f64::INFINITY)
            .expect("finite, non-negative rates");
        let imp = paper_implement(3.6);
        let drive = Drive {
            passes: across + 1,
            pass_length_m: g.row_length_m() + overrun,
            seed,
            ..Drive::default()
        };
        let config = JobConfig {
            prescription: prescription.clone().into(),
            max_rate,
            ..config(g, imp.clone(), exact(0.038), Direction::Forward)
        };
        let mut job = Job::new(config);
        for input in drive_inputs(&imp, drive) {
            for event in job.feed(input) {
                if let Event::RateChanged { rate } = event {
                    prop_assert!(rate.is_finite() && rate <= max_rate, "commanded {}", rate);
                }
            }
            let state = job.state();
            for x in [state.raw_distance_m, state.distance_m, state.rate, state.speed_m_s,
                      state.flow_kg_min, state.area_ha, state.amount_kg] {
                prop_assert!(x.is_finite(), "{:?}", state);
            }
            prop_assert!(state.rate <= max_rate);
            prop_assert!(state.applying || state.rate == 0.0);
        }
        for stay in job.stays() {
            prop_assert!(stay.rate <= max_rate, "{:?} above {}", stay, max_rate);
            let cell = CellIndex { m: stay.m, n: stay.n };
            prop_assert_eq!(prescription.rate(cell), Some(stay.rate));
            for x in [stay.from_m, stay.to_m, stay.area_ha, stay.rate, stay.amount_kg] {
                prop_assert!(x.is_finite(), "{:?}", stay);
            }
        }
        let json = serde_json::to_string(&job.state()).expect("serialises");
        prop_assert!(!json.contains("NaN") && !json.contains("inf"));
    }
}

#[test]
fn pausing_and_resuming_in_a_refused_cell_enters_it_again() {
    // One sensor of 100 pulses a revolution, so distances can be typed in.
    let g = grid(40.0, 3.6, 3, 1);
    let imp = implement(3.6, &[("encoder", 100)], "encoder");
    let mpp = std::f64::consts::PI * 0.62 / 100.0;
    let pulses_for = |m: f64| (m / mpp).round() as u32;
    let cells = [(CellIndex { m: 2, n: 1 }, 9000.0)];
    let prescription =
        Prescription::from_cells(&g, "kg/ha", 101.0, cells, f64::INFINITY).expect("finite");
    let mut job = Job::new(JobConfig {
        prescription: prescription.into(),
        ..config(g, imp, Correction::NONE, Direction::Forward)
    });
    let inputs = [
        sample(1, 0, &[0]),
        key(2, 0, Key::PassStart),
        sample(3, 20_000, &[pulses_for(50.0)]),
        sample(4, 21_000, &[pulses_for(52.0)]),
        key(5, 21_000, Key::Pause),
        sample(6, 22_000, &[pulses_for(54.0)]),
        key(7, 22_000, Key::Resume),
        sample(8, 30_000, &[pulses_for(85.0)]),
    ];
    let events = events_of(&mut job, &inputs);
    // Entered at 40 m, and again on resuming at 54 m; the pause itself clears nothing.
    assert_eq!(refused_of(&events), [(0, 2, 1, 9000.0), (0, 2, 1, 9000.0)]);
    assert_eq!(cleared_refused(&events), 1);
    assert!(matches!(
        events.last(),
        Some(Event::RateChanged { rate: 101.0 })
    ));
    let summary = &job.state().warnings[0];
    assert_eq!(
        (summary.code, summary.count, summary.active),
        (WarningCode::RateRefused, 2, false)
    );
    assert_eq!(
        job.stays().iter().map(|s| s.m).collect::<Vec<_>>(),
        [1],
        "cell 3 is still open"
    );
}
