//! The job where the controller is: what the controller really got, keys that arrive
//! late, and two copies of one job (a bridge's and the server's) that must agree.

use proptest::prelude::*;
use std::sync::Arc;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::recorded::{self, Recorded};
use wheelgrid_core::job::{
    Accuracy, Commanded, Control, Event, Input, Job, JobConfig, JobState, KeyPress, Sample, Stay,
    Warning,
};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SectionSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::{Drive, Simulator, Step};
use wheelgrid_core::units::{Direction, Key};

fn grid(l1: f64, along: u32, across: u32) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: l1,
        cell_width_m: 3.6,
        lean_deg: 0.0,
        cells_along: along,
        cells_across: across,
    })
    .expect("valid grid")
}

/// The study's implement, positioned by its encoder.
fn implement(delay_s: f64, sections: &[f64]) -> Implement {
    Implement::new(&ImplementSpec {
        metering_delay_s: delay_s,
        sections: sections
            .iter()
            .map(|&width_m| SectionSpec { width_m })
            .collect(),
        primary_sensor: "encoder".into(),
        ..ImplementSpec::study()
    })
    .expect("valid implement")
}

/// Rates that name the cell, `100 m + n`, so a stay says which cell's rate it got.
fn config(grid: FieldGrid, implement: Implement, marks_m: Vec<f64>) -> JobConfig {
    let cells: Vec<_> = grid
        .cells()
        .map(|c| (c, f64::from(100 * c.m + c.n)))
        .collect();
    let prescription =
        Prescription::from_cells(&grid, "kg/ha", 0.0, cells, DEFAULT_MAX_RATE).expect("valid");
    JobConfig {
        grid,
        implement,
        prescription: Arc::new(prescription),
        corrections: vec![Correction::Coefficient(0.0366); 2],
        start_direction: Direction::Forward,
        max_rate: DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy: Accuracy {
            marks_m,
            ..Accuracy::default()
        },
    }
}

fn steps(implement: &Implement, drive: Drive) -> Vec<Step> {
    Simulator::new(implement, drive).collect()
}

fn drive(passes: u32, pass_length_m: f64, seed: u64) -> Drive {
    Drive {
        passes,
        pass_length_m,
        slip: 0.038,
        slip_variation: 0.003,
        seed,
        ..Drive::default()
    }
}

/// The stream as a bridge sends it when some of the driver's keys are pressed on the cab
/// page and reach the bridge late: each such key leaves its place and is entered as the
/// bridge's next message once `delay_ms` of the bridge's clock has passed, still
/// carrying the moment it was pressed. Seqs are the bridge's, in stream order.
fn with_late_keys(inputs: &[Input], late: &[(usize, u64)]) -> Vec<Input> {
    let mut waiting: Vec<(u64, KeyPress)> = Vec::new();
    let mut out = Vec::new();
    let put = |out: &mut Vec<Input>, input: Input| {
        let seq = out.len() as u64 + 1;
        out.push(match input {
            Input::Sample(s) => Input::Sample(Sample { seq, ..s }),
            Input::Key(k) => Input::Key(KeyPress {
                seq: Some(seq),
                ..k
            }),
            Input::Boot => Input::Boot,
        });
    };
    for (i, input) in inputs.iter().enumerate() {
        if let Input::Key(k) = input
            && let Some(&(_, delay)) = late.iter().find(|(at, _)| *at == i)
        {
            waiting.push((k.t_ms + delay, *k));
            continue;
        }
        if let Input::Sample(s) = input {
            waiting.sort_by_key(|w| w.0);
            while waiting.first().is_some_and(|w| w.0 <= s.t_ms) {
                let (_, k) = waiting.remove(0);
                put(&mut out, Input::Key(k));
            }
        }
        put(&mut out, *input);
    }
    for (_, k) in waiting {
        put(&mut out, Input::Key(k));
    }
    out
}

fn diverged(job: &Job) -> u64 {
    job.state()
        .warnings
        .iter()
        .filter(|w| w.code == "command_diverged")
        .map(|w| w.count)
        .sum()
}

#[test]
fn a_backlog_is_recorded_at_the_rate_the_controller_held_and_marked_not_commanded() {
    // One 280 m pass over 40 m cells whose rates differ; the controller hears nothing
    // from 30 s to 70 s of the pass (a protocol-1 bridge in a dip: only backlog arrives).
    let g = grid(40.0, 7, 1);
    let imp = implement(0.0, &[]);
    let d = Drive {
        slip_variation: 0.0,
        ..drive(1, 279.0, 3)
    };
    let steps = steps(&imp, d);
    let start = steps
        .iter()
        .find(|s| matches!(s.input(), Input::Key(k) if k.key == Key::PassStart))
        .expect("pass start")
        .t_ms;
    let in_dip = |t: u64| t >= start + 30_000 && t < start + 70_000;
    let mut job = Job::new(config(g, imp, Vec::new()));
    // What the controller had, at each true distance: the job's command while it heard
    // it, the last one it heard while in the dip.
    let mut had: Vec<(f64, f64)> = Vec::new();
    for step in &steps {
        let control = if in_dip(step.t_ms) {
            Control::Held
        } else {
            Control::Followed
        };
        job.feed_with(step.input(), &control);
        had.push((step.true_distance_m, job.controller().rate));
    }
    job.finish();
    let stays = job.stays();
    let held: Vec<&Stay> = stays.iter().filter(|s| !s.commanded).collect();
    assert!(!held.is_empty(), "{stays:?}");
    // Every stretch not commanded is at the rate of the cell the dip began in.
    let (dip_m, _) = had[steps.iter().position(|s| in_dip(s.t_ms)).expect("dip")];
    let dip_cell = (dip_m * 1.0366 / 40.0).floor() as u32 + 1;
    for s in &held {
        assert_eq!(s.rate, f64::from(100 * dip_cell + 1), "{s:?}");
        assert!(s.m > dip_cell, "{s:?}");
    }
    // No stay claims a rate the controller did not have, beyond a sample's travel: the
    // record at each place is what the controller had when the implement was there.
    let corrected = |true_m: f64| true_m * 1.038 * (1.0 - 0.0366);
    for &(true_m, rate) in had.iter().filter(|(m, _)| *m > 1.0 && *m < 278.0) {
        let s_m = corrected(true_m);
        if let Some(stay) = stays
            .iter()
            .find(|s| s.from_m + 0.5 < s_m && s_m < s.to_m - 0.5)
        {
            assert_eq!(stay.rate, rate, "at {s_m:.1} m: {stay:?}");
        }
    }
    // The cells before the dip and after it got their own rates, as commanded.
    for s in stays.iter().filter(|s| s.commanded) {
        assert_eq!(s.rate, f64::from(100 * s.m + 1), "{s:?}");
    }
}

#[test]
fn a_report_equal_to_the_jobs_own_changes_nothing_and_one_that_differs_is_warned_and_followed() {
    let g = grid(40.0, 7, 2);
    let imp = implement(0.0, &[1.8, 1.8]);
    let inputs: Vec<Input> = steps(&imp, drive(2, 279.0, 5))
        .iter()
        .map(Step::input)
        .collect();
    let c = config(g, imp, Vec::new());
    let own = Job::replay(c.clone(), inputs.iter().copied());
    // The same job told, for each input, what its own copy commanded.
    let mut bridge = Job::new(c.clone());
    let mut told = Job::new(c.clone());
    for &input in &inputs {
        bridge.feed(input);
        let report = Control::Reported {
            commanded: Arc::new(bridge.controller().clone()),
            check: true,
        };
        told.feed_with(input, &report);
    }
    assert_eq!(told.stays(), own.stays());
    assert_eq!(diverged(&told), 0);
    // A bridge that reports 10 % more in one stretch: warned (at most once a minute),
    // and the record says what it put down.
    let mut wrong = Job::new(c);
    let mut reference = Job::new(own.config().clone());
    let mut seq_warned = Vec::new();
    for (i, &input) in inputs.iter().enumerate() {
        reference.feed(input);
        let mut commanded = reference.controller().clone();
        if (600..1200).contains(&i) && commanded.applying {
            commanded.rate *= 1.1;
            for s in &mut commanded.sections {
                s.rate *= 1.1;
            }
        }
        let events = wrong.feed_with(
            input,
            &Control::Reported {
                commanded: Arc::new(commanded),
                check: true,
            },
        );
        for e in events {
            if let Event::Warned(Warning::CommandDiverged { seq, .. }) = e {
                seq_warned.push(seq);
            }
        }
    }
    assert_eq!(seq_warned.len(), 1, "once in the minute: {seq_warned:?}");
    let off: Vec<&Stay> = wrong.stays().iter().filter(|s| !s.commanded).collect();
    assert!(!off.is_empty());
    for s in off {
        let prescribed = f64::from(100 * s.m + s.n);
        assert!((s.rate - prescribed * 1.1).abs() < 1e-9, "{s:?}");
    }
}

#[test]
fn a_late_pass_end_and_pass_start_are_placed_where_they_were_pressed() {
    // Pass end at the row's end and the next pass start, pressed on the cab page while its
    // link was down, reach the job 38 s after the pass end was pressed, one after the
    // other (the browser run); and, in another run, in the other order.
    let g = grid(40.0, 7, 3);
    let imp = implement(0.0, &[]);
    let steps = steps(&imp, drive(3, 279.0, 11));
    let inputs: Vec<Input> = steps.iter().map(Step::input).collect();
    let keys: Vec<(usize, u64)> = inputs
        .iter()
        .enumerate()
        .filter_map(|(i, input)| match input {
            Input::Key(k) => Some((i, k.t_ms)),
            _ => None,
        })
        .collect();
    // Keys: pass_start 0, pass_end 0, pass_start 1, pass_end 1, ...
    let ((end, t_end), (start, t_start)) = (keys[1], keys[2]);
    let in_order = [(end, 38_000), (start, t_end + 38_100 - t_start)];
    let reversed = [(end, 38_000), (start, t_end + 37_900 - t_start)];
    let in_time = Job::replay(
        config(g.clone(), imp.clone(), Vec::new()),
        with_late_keys(&inputs, &[]),
    );
    for (late, ordered) in [(in_order, true), (reversed, false)] {
        let mut job = Job::new(config(g.clone(), imp.clone(), Vec::new()));
        let mut placed = Vec::new();
        for input in with_late_keys(&inputs, &late) {
            for e in job.feed(input) {
                if let Event::KeyPlaced(k) = e {
                    placed.push(k);
                }
            }
        }
        placed.sort_by_key(|k| k.key != Key::PassEnd);
        assert_eq!(placed.len(), 2, "{placed:?}");
        assert_eq!((placed[0].key, placed[0].pass), (Key::PassEnd, 0));
        // Arriving first, the pass start was placed in pass 0 (and ignored there) until
        // the pass end came and was placed before it.
        let start_pass = if ordered { 1 } else { 0 };
        assert_eq!(
            (placed[1].key, placed[1].pass),
            (Key::PassStart, start_pass)
        );
        assert!((placed[0].distance_m - 279.0 * 1.038 * (1.0 - 0.0366)).abs() < 1.0);
        // 38 s at 2.5 m/s: a turn of 12 m, then the next pass.
        assert!((37_900..=38_000).contains(&placed[0].late_ms), "{placed:?}");
        assert!(
            (placed[0].late_m - 38.0 * 2.5 * 1.038 * (1.0 - 0.0366)).abs() < 6.0,
            "{placed:?}"
        );
        // The passes, phases and distances follow the presses as if they had come in
        // time.
        let (a, b) = (in_time.state(), job.state());
        assert_eq!(
            (a.pass, a.direction, a.phase),
            (b.pass, b.direction, b.phase)
        );
        assert!((a.distance_m - b.distance_m).abs() < 1e-9);
        // Pass 0 ends where it was pressed, not 95 m later; pass 1's cells are recorded
        // from where the controller got them, and nothing before that claims a rate.
        let pass0_end = |j: &Job| {
            j.stays()
                .iter()
                .filter(|s| s.pass == 0)
                .map(|s| s.to_m)
                .fold(0.0, f64::max)
        };
        assert!((pass0_end(&job) - pass0_end(&in_time)).abs() < 1e-9);
        let first_of_pass1 = |j: &Job| {
            j.stays()
                .iter()
                .filter(|s| s.pass == 1)
                .map(|s| s.from_m)
                .fold(f64::INFINITY, f64::min)
        };
        let late_from = first_of_pass1(&job);
        assert!(
            !ordered || (late_from - placed[1].late_m).abs() < 1.0,
            "pass 1 is recorded from {late_from:.1} m, the press arrived {:.1} m in",
            placed[1].late_m
        );
        assert_eq!(first_of_pass1(&in_time), 0.0);
        // From there on the two records agree.
        let after = |j: &Job| -> Vec<(u32, u32, u32)> {
            j.stays()
                .iter()
                .filter(|s| s.pass >= 2)
                .map(|s| (s.pass, s.m, s.n))
                .collect()
        };
        assert_eq!(after(&job), after(&in_time));
        assert_eq!(b.late_keys.len(), 2);
    }
}

#[test]
fn a_key_later_than_the_history_is_not_placed_and_says_so() {
    let g = grid(40.0, 7, 3);
    let imp = implement(0.0, &[]);
    let inputs: Vec<Input> = steps(&imp, drive(2, 279.0, 2))
        .iter()
        .map(Step::input)
        .collect();
    let mut job = Job::replay(config(g, imp, Vec::new()), inputs.iter().copied());
    let last = inputs.len() as u64;
    let t = job.state().warnings.len();
    let newest = inputs
        .iter()
        .filter_map(|i| match i {
            Input::Sample(s) => Some(s.t_ms),
            _ => None,
        })
        .max()
        .expect("samples");
    job.feed(Input::Key(KeyPress {
        seq: Some(last + 1),
        t_ms: newest - 200_000,
        key: Key::Marker,
    }));
    let state = job.state();
    assert_eq!(state.warnings.len(), t + 1);
    let w = state.warnings.last().expect("warned");
    assert!(
        matches!(&w.latest, Warning::KeyIgnored { reason, .. } if reason.contains("200 s") && reason.contains("press it again")),
        "{w:?}"
    );
}

/// A drive for the two-copy property: a field with marks, sections or not, a metering
/// delay or not, and some of the driver's keys pressed on the cab page, arriving late.
fn random_drive(
    seed: u64,
    sections: bool,
    delay_s: f64,
    late: &[(usize, u64)],
) -> (JobConfig, Vec<Input>) {
    let g = grid(25.0, 12, 4);
    let imp = implement(delay_s, if sections { &[1.2, 1.2, 1.2] } else { &[] });
    let d = Drive {
        marks_m: vec![100.0, 200.0],
        mark_error_m: 0.3,
        ..drive(4, 299.0, seed)
    };
    let inputs: Vec<Input> = steps(&imp, d).iter().map(Step::input).collect();
    let keys: Vec<usize> = inputs
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i, Input::Key(_)))
        .map(|(i, _)| i)
        .collect();
    let late: Vec<(usize, u64)> = late
        .iter()
        .map(|&(k, delay)| (keys[k % keys.len()], delay))
        .collect();
    (
        config(g, imp, vec![100.0, 200.0]),
        with_late_keys(&inputs, &late),
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// The bridge's copy (which commands the controller) and the server's (told what the
    /// bridge commanded, and checking it) agree on every message, through late keys, and
    /// a copy rebuilt at any moment from the recorded inputs, as a job frame carries them
    /// to a restarted bridge, goes on agreeing.
    #[test]
    fn two_copies_fed_the_same_stream_agree_for_every_message(
        seed: u64,
        sections: bool,
        delayed: bool,
        late in proptest::collection::vec((0usize..40, 0u64..150_000), 0..5),
        rebuild_at in proptest::collection::vec(0usize..20_000, 0..3),
    ) {
        let delay_s = if delayed { 1.5 } else { 0.0 };
        let (config, inputs) = random_drive(seed, sections, delay_s, &late);
        let mut bridge = Job::new(config.clone());
        let mut server = Job::new(config.clone());
        let mut recorded: Vec<Recorded> = Vec::new();
        for (i, &input) in inputs.iter().enumerate() {
            if rebuild_at.contains(&i) {
                let rows = recorded::encode(&recorded);
                let text = serde_json::to_string(&rows).expect("json");
                let rows: Vec<recorded::Row> = serde_json::from_str(&text).expect("rows");
                let mut again = Job::new(config.clone());
                for r in recorded::decode(&rows).expect("decode") {
                    again.feed_with(r.input, &r.control);
                }
                prop_assert_eq!(again.state(), server.state());
                bridge = again;
            }
            bridge.feed(input);
            let control = Control::Reported {
                commanded: Arc::new(bridge.controller().clone()),
                check: true,
            };
            server.feed_with(input, &control);
            recorded.push(Recorded { input, control });
            prop_assert_eq!(bridge.commanded(), server.commanded(), "message {}", i);
        }
        prop_assert_eq!(diverged(&server), 0);
        // Every message was checked (a late key's is checked where it arrived).
        let state = server.state();
        prop_assert_eq!((state.commands_checked, state.commands_diverged), (inputs.len() as u64, 0));
        prop_assert_eq!(bridge.stays(), server.stays());
        let replayed = Job::replay(config, inputs.iter().copied());
        prop_assert_eq!(replayed.stays(), server.stays());
        // The same state, but for the counts of reports checked (a copy fed its own
        // commands checks none).
        let unchecked = |job: &Job| JobState {
            commands_checked: 0,
            ..job.state()
        };
        prop_assert_eq!(unchecked(&replayed), unchecked(&bridge));
    }
}

#[test]
fn the_commanded_part_is_what_a_command_carries() {
    let g = grid(40.0, 7, 2);
    let imp = implement(0.0, &[1.8, 1.8]);
    let mut job = Job::new(config(g, imp.clone(), Vec::new()));
    for step in steps(&imp, drive(1, 100.0, 1)).iter().take(200) {
        job.feed(step.input());
        let command = job.command(7, step.seq);
        assert_eq!(Commanded::of_command(&command), job.commanded());
        assert_eq!(job.controller(), &job.commanded());
    }
}
