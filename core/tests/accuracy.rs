//! Reference marks, the segment coefficient and the pass check, look-ahead and sections
//! (docs/method.md sections 7 to 9), driven by hand-made inputs whose ground truth the
//! test knows.

use proptest::prelude::*;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{
    Accuracy, Event, Input, Job, JobConfig, JobState, KeyPress, Sample, Stay, Warning,
};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SectionSpec, SensorCounts, SensorSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::units::{Direction, Key};

const CELL_M: f64 = 40.0;
const WIDTH_M: f64 = 3.6;

/// One encoder of 360 pulses a turn on a 0.62 m wheel.
fn implement() -> Implement {
    delayed_implement(0.0)
}

/// [`implement`] metering with a delay.
fn delayed_implement(metering_delay_s: f64) -> Implement {
    sectioned_implement(WIDTH_M, &[], metering_delay_s)
}

/// An implement `width` wide with sections of these widths.
fn sectioned_implement(width: f64, sections: &[f64], metering_delay_s: f64) -> Implement {
    Implement::new(&ImplementSpec {
        metering_delay_s,
        sections: sections
            .iter()
            .map(|&width_m| SectionSpec { width_m })
            .collect(),
        working_width_m: width,
        wheel_diameter_m: 0.62,
        sensors: vec![SensorSpec::wheel("encoder", 360)],
        primary_sensor: "encoder".into(),
    })
    .expect("valid implement")
}

fn metres_per_pulse() -> f64 {
    std::f64::consts::PI * 0.62 / 360.0
}

/// A field of `along` 40 m cells in one column of 3.6 m, the rate naming the cell.
fn config(along: u32, marks_m: Vec<f64>, correction: Correction, start: Direction) -> JobConfig {
    grid_config(along, 1, WIDTH_M, marks_m, correction, start)
}

/// A field of `along` by `across` cells 40 m long and `cell_width` wide, the rate
/// `100 m + n` naming the cell, worked by [`implement`].
fn grid_config(
    along: u32,
    across: u32,
    cell_width: f64,
    marks_m: Vec<f64>,
    correction: Correction,
    start: Direction,
) -> JobConfig {
    let grid = FieldGrid::new(GridSpec {
        cell_length_m: CELL_M,
        cell_width_m: cell_width,
        lean_deg: 0.0,
        cells_along: along,
        cells_across: across,
    })
    .expect("valid grid");
    let cells = grid
        .cells()
        .map(|c| (c, f64::from(100 * c.m + c.n)))
        .collect::<Vec<_>>();
    let prescription = Prescription::from_cells(&grid, "kg/ha", 0.0, cells, DEFAULT_MAX_RATE)
        .expect("valid prescription");
    JobConfig {
        grid,
        implement: implement(),
        prescription: prescription.into(),
        corrections: vec![correction],
        start_direction: start,
        max_rate: DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy: Accuracy {
            marks_m,
            ..Accuracy::default()
        },
    }
}

/// A tractor whose wheel reads `1 + slip` metres for every metre of ground, the slip
/// changing along the pass as `slip(ground)` says. It keeps the ground truth.
struct Tractor {
    seq: u64,
    t_ms: u64,
    raw_m: f64,
    ground_m: f64,
    inputs: Vec<Input>,
}

impl Tractor {
    fn new() -> Tractor {
        let mut t = Tractor {
            seq: 0,
            t_ms: 0,
            raw_m: 0.0,
            ground_m: 0.0,
            inputs: Vec::new(),
        };
        t.sample();
        t
    }

    fn sample(&mut self) {
        self.seq += 1;
        let pulses = (self.raw_m / metres_per_pulse()).round() as u32;
        self.inputs.push(Input::Sample(Sample {
            seq: self.seq,
            t_ms: self.t_ms,
            counts: SensorCounts::from_slice(&[pulses]),
        }));
    }

    fn press(&mut self, key: Key) {
        self.seq += 1;
        self.inputs.push(Input::Key(KeyPress {
            seq: Some(self.seq),
            t_ms: self.t_ms,
            key,
        }));
    }

    /// Drives `metres` of ground in 0.5 m steps at 2.5 m/s.
    fn drive(&mut self, metres: f64, slip: impl Fn(f64) -> f64) {
        let steps = (metres / 0.5).round() as u64;
        for _ in 0..steps {
            self.raw_m += 0.5 * (1.0 + slip(self.ground_m));
            self.ground_m += 0.5;
            self.t_ms += 200;
            self.sample();
        }
    }
}

fn feed(job: &mut Job, tractor: &mut Tractor) -> Vec<Event> {
    tractor.inputs.drain(..).flat_map(|i| job.feed(i)).collect()
}

fn anchored(events: &[Event]) -> Vec<(f64, f64, f64, f64)> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Anchored {
                mark_m,
                from_m,
                to_m,
                coefficient,
                ..
            } => Some((*mark_m, *from_m, *to_m, *coefficient)),
            _ => None,
        })
        .collect()
}

/// The pulse count rounds the raw distance to 5.4 mm.
fn near(a: f64, b: f64) -> bool {
    (a - b).abs() < 0.02
}

#[test]
fn a_marker_within_the_window_re_anchors_at_the_mark_and_carries_the_segment_coefficient() {
    let mut job = Job::new(config(
        25,
        vec![200.0, 400.0, 600.0, 800.0],
        Correction::NONE,
        Direction::Forward,
    ));
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(200.0, |_| 0.05);
    feed(&mut job, &mut t);
    // Uncorrected, 200 m of ground at 5 % slip read 210 m.
    assert!(near(job.state().distance_m, 210.0), "{:?}", job.state());
    t.press(Key::Marker);
    let events = feed(&mut job, &mut t);
    let [(mark, from, to, u)] = anchored(&events)[..] else {
        panic!("one anchor: {events:?}");
    };
    assert_eq!((mark, to), (200.0, 200.0));
    assert!(near(from, 210.0) && (u - 0.05).abs() < 1e-3, "{from} {u}");
    let state = job.state();
    assert_eq!((state.distance_m, state.anchors), (200.0, 1));
    assert!((state.coefficient - 0.05).abs() < 1e-3);
    // The record of the segment ends at the mark, its cells where they went: five
    // stays from 0 to 200 m, the area what 200 m of a 3.6 m boom cover.
    let recorded: f64 = job.stays().iter().map(|s| s.to_m - s.from_m).sum();
    let open = state.area_ha * 10_000.0 / WIDTH_M - recorded;
    assert!(near(recorded + open, 200.0), "{recorded} + {open}");
    assert!(job.stays().iter().all(|s| s.to_m <= 200.0 + 1e-9));
    // The segment's 5 % corrects what follows: the next 200 m at the same slip land on
    // the next mark.
    t.drive(200.0, |_| 0.05);
    feed(&mut job, &mut t);
    assert!(near(job.state().distance_m, 400.0), "{:?}", job.state());
    t.press(Key::Marker);
    let events = feed(&mut job, &mut t);
    let [(400.0, from, 400.0, _)] = anchored(&events)[..] else {
        panic!("anchored at 400: {events:?}");
    };
    assert!(near(from, 400.0), "{from}");
    // ... and the next pass starts with it.
    t.drive(600.0, |_| 0.05);
    t.press(Key::PassEnd);
    t.drive(10.0, |_| 0.05);
    t.press(Key::PassStart);
    t.drive(100.0, |_| 0.05);
    feed(&mut job, &mut t);
    let state = job.state();
    assert_eq!((state.pass, state.anchors), (1, 0));
    assert!(near(state.distance_m, 100.0), "{state:?}");
}

#[test]
fn a_press_with_no_mark_in_the_window_is_ignored_and_names_the_nearest() {
    let mut job = Job::new(config(
        25,
        vec![200.0, 400.0],
        Correction::NONE,
        Direction::Forward,
    ));
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(100.0, |_| 0.05);
    t.press(Key::Marker);
    let events = feed(&mut job, &mut t);
    assert!(anchored(&events).is_empty());
    let found = events.iter().find_map(|e| match e {
        Event::Warned(Warning::MarkNotFound {
            pass,
            mark_m,
            distance_m,
            at_m,
        }) => Some((*pass, *mark_m, *distance_m, *at_m)),
        _ => None,
    });
    let (0, 200.0, distance, at) = found.expect("mark_not_found") else {
        panic!("{found:?}");
    };
    assert!(near(distance, 95.0), "{distance}");
    assert!(near(at, 105.0), "the implement was placed at {at} m");
    let state = job.state();
    assert_eq!(state.anchors, 0);
    assert!(near(state.distance_m, 105.0));
}

#[test]
fn a_reverse_pass_meets_the_marks_from_the_far_end() {
    let mut job = Job::new(config(
        25,
        vec![200.0, 800.0],
        Correction::NONE,
        Direction::Reverse,
    ));
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(200.0, |_| 0.04);
    t.press(Key::Marker);
    let events = feed(&mut job, &mut t);
    let [(800.0, from, 200.0, u)] = anchored(&events)[..] else {
        panic!("the mark at 800 m is 200 m into a reverse pass: {events:?}");
    };
    assert!(near(from, 208.0) && (u - 0.04).abs() < 1e-3, "{from} {u}");
    // 200 m into the reverse pass is cell 20 of 25.
    assert_eq!(job.state().m, Some(20));
}

#[test]
fn a_field_without_marks_positions_as_the_study_does() {
    let inputs = |press: bool| {
        let mut t = Tractor::new();
        t.press(Key::PassStart);
        t.drive(190.0, |g| 0.03 + 0.01 * (g / 50.0).sin());
        if press {
            t.press(Key::Marker);
        }
        t.drive(89.0, |_| 0.035);
        t.press(Key::PassEnd);
        t.inputs
    };
    let config = config(
        7,
        vec![],
        Correction::Coefficient(0.038),
        Direction::Forward,
    );
    let with = Job::replay(config.clone(), inputs(true));
    let without = Job::replay(config, inputs(false));
    assert_eq!(with.stays(), without.stays());
    assert_eq!(with.state().distance_m, without.state().distance_m);
    assert!((with.state().coefficient - 0.038).abs() < 1e-12);
}

#[test]
fn the_pass_check_warns_a_pass_that_differs_from_the_row() {
    let check = |ground: f64| {
        let mut t = Tractor::new();
        t.press(Key::PassStart);
        t.drive(ground, |_| 0.0);
        t.press(Key::PassEnd);
        let job = Job::replay(
            config(7, vec![], Correction::NONE, Direction::Forward),
            t.inputs,
        );
        job.state()
            .warnings
            .iter()
            .find(|w| w.code == "pass_length")
            .map(|w| w.latest.clone())
    };
    // The row is 280 m: 2 % is 5.6 m.
    assert_eq!(check(276.0), None);
    assert_eq!(check(285.0), None);
    let Some(Warning::PassLength {
        pass: 0,
        distance_m,
        row_length_m: 280.0,
    }) = check(270.0)
    else {
        panic!("a pass 10 m short is warned");
    };
    assert!(near(distance_m, 270.0));
}

#[test]
fn the_uncertainty_grows_from_the_last_anchor_and_warns_past_half_a_cell() {
    let mut config = config(25, vec![400.0], Correction::NONE, Direction::Forward);
    config.accuracy.residual_per_m = 0.05;
    let mut job = Job::new(config);
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(300.0, |_| 0.0);
    let events = feed(&mut job, &mut t);
    let warned: Vec<f64> = events
        .iter()
        .filter_map(|e| match e {
            Event::Warned(Warning::PositionUncertain { uncertainty_m, .. }) => Some(*uncertainty_m),
            _ => None,
        })
        .collect();
    // At 5 % a metre the uncertainty passes half a cell (20 m) 400 m after the anchor (the
    // pass start); at 300 m it is 15 m.
    assert!(warned.is_empty(), "{warned:?}");
    assert!(near(job.state().uncertainty_m, 15.0));
    t.drive(100.5, |_| 0.0);
    let events = feed(&mut job, &mut t);
    assert_eq!(
        events
            .iter()
            .filter(|e| matches!(e, Event::Warned(Warning::PositionUncertain { .. })))
            .count(),
        1
    );
    // An anchor starts it again from 0.
    t.press(Key::Marker);
    feed(&mut job, &mut t);
    assert_eq!(job.state().uncertainty_m, 0.0);
}

/// Where the rate on the ground became each cell's: the start of the first stay of the
/// pass carrying that cell's rate (`100 m + 1`), and where the command for it was sent.
fn rate_changes(look_ahead: bool) -> (Vec<f64>, Vec<f64>) {
    let mut config = config(7, vec![], Correction::NONE, Direction::Forward);
    config.implement = delayed_implement(2.0);
    config.accuracy.without_look_ahead = !look_ahead;
    let mut job = Job::new(config);
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(270.0, |_| 0.0);
    t.press(Key::PassEnd);
    let mut commanded = Vec::new();
    for input in t.inputs.drain(..) {
        for e in job.feed(input) {
            if let Event::RateChanged { rate } = e
                && rate > 150.0
            {
                // Where the implement was at the message that decided it.
                commanded.push((rate, job.state().distance_m));
            }
        }
    }
    let landed = (2..=7)
        .map(|m| {
            let rate = f64::from(100 * m + 1);
            job.stays()
                .iter()
                .find(|s| s.rate == rate)
                .map_or(f64::NAN, |s| s.from_m)
        })
        .collect();
    let sent = (2..=7)
        .map(|m| {
            let rate = f64::from(100 * m + 1);
            commanded
                .iter()
                .find(|c| c.0 == rate)
                .map_or(f64::NAN, |c| c.1)
        })
        .collect();
    (landed, sent)
}

#[test]
fn with_a_two_second_delay_look_ahead_lands_each_rate_at_its_boundary() {
    // 2.5 m/s for 2 s: each command goes 5 m before the boundary, and lands on it.
    let (landed, sent) = rate_changes(true);
    for (i, (at, from)) in landed.iter().zip(&sent).enumerate() {
        let boundary = 40.0 * (i as f64 + 1.0);
        assert!(
            (at - boundary).abs() < 0.5,
            "cell {}: landed at {at}",
            i + 2
        );
        assert!(
            (from - (boundary - 5.0)).abs() < 0.5,
            "cell {}: sent at {from}",
            i + 2
        );
    }
    // Without it, each rate lands speed x delay past its boundary (and up to a sample's
    // 0.5 m more: the boundary is seen at the first sample past it).
    let (late, _) = rate_changes(false);
    for (i, at) in late.iter().enumerate() {
        let boundary = 40.0 * (i as f64 + 1.0);
        let past = at - boundary;
        assert!(
            (5.0..=5.6).contains(&past),
            "cell {}: landed {past} m past",
            i + 2
        );
    }
}

#[test]
fn with_a_delay_the_record_is_what_landed_and_the_pass_begins_dry() {
    let mut config = config(7, vec![], Correction::NONE, Direction::Forward);
    config.implement = delayed_implement(2.0);
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(270.0, |_| 0.0);
    t.press(Key::PassEnd);
    let job = Job::replay(config, t.inputs);
    let stays = job.stays();
    // The first command lands 2 s in: nothing on the first 5 m.
    assert!((stays[0].from_m - 5.0).abs() < 0.3, "{:?}", stays[0]);
    // Stays follow one another without gaps or overlaps to the pass end, each a piece
    // of one cell at one landed rate, and the totals are their sums.
    for w in stays.windows(2) {
        assert!((w[1].from_m - w[0].to_m).abs() < 1e-9, "{w:?}");
    }
    assert!((stays.last().expect("stays").to_m - 270.0).abs() < 0.3);
    let amount: f64 = stays.iter().map(|s| s.amount_kg).sum();
    assert!((job.state().amount_kg - amount).abs() < 1e-9);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// With a mark at every cell boundary, pressed at each, the job is exactly where the
    /// implement is after every press, whatever the slip of each cell, and the record
    /// covers exactly the ground the pass did.
    #[test]
    fn with_marks_at_every_boundary_the_record_is_exact_whatever_the_slip(
        slips in proptest::collection::vec(-0.02f64..0.09, 7),
        reverse in any::<bool>(),
    ) {
        let marks: Vec<f64> = (1..7).map(|i| f64::from(i) * CELL_M).collect();
        let direction = if reverse { Direction::Reverse } else { Direction::Forward };
        let mut job = Job::new(config(7, marks, Correction::NONE, direction));
        let mut t = Tractor::new();
        t.press(Key::PassStart);
        feed(&mut job, &mut t);
        for (i, slip) in slips.iter().enumerate().take(6) {
            t.drive(CELL_M, |_| *slip);
            t.press(Key::Marker);
            feed(&mut job, &mut t);
            let state = job.state();
            prop_assert_eq!(state.anchors as usize, i + 1);
            prop_assert!((state.distance_m - t.ground_m).abs() < 1e-9, "{:?}", state);
        }
        t.drive(CELL_M - 1.0, |_| slips[6]);
        t.press(Key::PassEnd);
        feed(&mut job, &mut t);
        let covered_to_last_mark: f64 = job
            .stays()
            .iter()
            .map(|s| {
                let (from_m, to_m) = s.placed_m();
                to_m.min(6.0 * CELL_M) - from_m.min(6.0 * CELL_M)
            })
            .sum();
        prop_assert!((covered_to_last_mark - 6.0 * CELL_M).abs() < 1e-6, "{}", covered_to_last_mark);
        // Every stay's figures agree with its own placed length.
        for s in job.stays() {
            let (from_m, to_m) = s.placed_m();
            prop_assert!(to_m >= from_m);
            let area = (to_m - from_m) * WIDTH_M / 10_000.0;
            prop_assert!((s.area_ha - area).abs() < 1e-12);
        }
    }
}

/// A 12 m boom of three 4 m sections over 6 m columns, 3 cells along and `across` wide.
fn boom_config(across: u32, metering_delay_s: f64) -> JobConfig {
    let mut config = grid_config(3, across, 6.0, vec![], Correction::NONE, Direction::Forward);
    config.implement = sectioned_implement(12.0, &[4.0, 4.0, 4.0], metering_delay_s);
    config
}

fn section_cells(state: &JobState) -> Vec<(Option<u32>, Option<u32>, f64, bool)> {
    state
        .sections
        .iter()
        .map(|s| (s.m, s.n, s.rate, s.applying))
        .collect()
}

#[test]
fn each_section_is_commanded_the_cell_under_its_centre_left_to_right() {
    let mut job = Job::new(boom_config(4, 0.0));
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(50.0, |_| 0.0);
    feed(&mut job, &mut t);
    // Forward on pass 0 (x 0..12) the centres are at 2, 6 and 10 m: columns 1, 1 (a
    // centre on a boundary is in the column to its left) and 2. The whole implement
    // keeps the column under its outer edge.
    let state = job.state();
    assert_eq!((state.m, state.n, state.rate), (Some(2), Some(2), 202.0));
    assert_eq!(
        section_cells(&state),
        [
            (Some(2), Some(1), 201.0, true),
            (Some(2), Some(1), 201.0, true),
            (Some(2), Some(2), 202.0, true),
        ]
    );
    t.press(Key::PassEnd);
    t.press(Key::PassStart);
    t.drive(10.0, |_| 0.0);
    feed(&mut job, &mut t);
    // In reverse on pass 1 (x 12..24) the left section is at the high x: 22, 18, 14 m.
    assert_eq!(
        section_cells(&job.state()),
        [
            (Some(3), Some(4), 304.0, true),
            (Some(3), Some(3), 303.0, true),
            (Some(3), Some(3), 303.0, true),
        ]
    );
    job.finish();
    // Every stay is one section's, its area that section's width.
    let of = |section: u32| -> Vec<Stay> {
        job.stays()
            .iter()
            .filter(|s| s.section == Some(section))
            .copied()
            .collect()
    };
    // The wheel counts in 5.4 mm pulses: stays end within one of where the test drove.
    let first: Vec<(u32, u32, f64, f64)> =
        of(0).iter().map(|s| (s.m, s.n, s.from_m, s.to_m)).collect();
    let expected = [(1, 1, 0.0, 40.0), (2, 1, 40.0, 50.0), (3, 4, 0.0, 10.0)];
    assert_eq!(first.len(), expected.len(), "{first:?}");
    for (got, want) in first.iter().zip(expected) {
        assert_eq!((got.0, got.1), (want.0, want.1), "{first:?}");
        assert!(
            (got.2 - want.2).abs() < 0.01 && (got.3 - want.3).abs() < 0.01,
            "{first:?}"
        );
    }
    for s in job.stays() {
        assert!(
            (s.area_ha - (s.to_m - s.from_m) * 4.0 / 10_000.0).abs() < 1e-12,
            "{s:?}"
        );
        assert_eq!(s.rate, f64::from(100 * s.m + s.n));
    }
    assert!(job.stays().iter().all(|s| s.section.is_some()));
    let state = job.state();
    assert!((state.area_ha - 60.0 * 12.0 / 10_000.0).abs() < 1e-5);
    let amount = 4.0 / 10_000.0
        * (40.0 * (101.0 + 101.0 + 102.0)
            + 10.0 * (201.0 + 201.0 + 202.0)
            + 10.0 * (304.0 + 303.0 + 303.0));
    assert!(
        (state.amount_kg - amount).abs() < 0.01,
        "{} vs {amount}",
        state.amount_kg
    );
}

#[test]
fn over_the_field_edge_the_sections_outside_stop_and_the_rest_apply() {
    // Three columns (18 m): pass 1 in reverse covers x 12..24, so its left section
    // (centre 22 m) and the outer edge are beyond the field.
    let drive = |config: JobConfig| {
        let mut job = Job::new(config);
        let mut t = Tractor::new();
        t.press(Key::PassStart);
        t.drive(120.0, |_| 0.0);
        t.press(Key::PassEnd);
        t.press(Key::PassStart);
        t.drive(20.0, |_| 0.0);
        feed(&mut job, &mut t);
        job
    };
    let job = drive(boom_config(3, 0.0));
    let state = job.state();
    assert!(
        !state.applying,
        "the one-channel command stops: its outer edge is outside"
    );
    assert_eq!(state.rate, 0.0);
    assert_eq!(
        section_cells(&state),
        [
            (None, None, 0.0, false),
            (Some(3), Some(3), 303.0, true),
            (Some(3), Some(3), 303.0, true),
        ]
    );
    assert!(
        state.warnings.iter().all(|w| w.code != "outside_field"),
        "{:?}",
        state.warnings
    );
    let pass_1: Vec<Option<u32>> = job
        .stays()
        .iter()
        .filter(|s| s.pass == 1)
        .map(|s| s.section)
        .collect();
    assert!(
        pass_1.is_empty(),
        "the open stays close at the pass end: {pass_1:?}"
    );
    assert!((state.area_ha - (120.0 * 12.0 + 20.0 * 8.0) / 10_000.0).abs() < 1e-5);
    // Without sections the implement is outside as a whole, as the study has it.
    let mut one = boom_config(3, 0.0);
    one.implement = sectioned_implement(12.0, &[], 0.0);
    let state = drive(one).state();
    assert!(
        state
            .warnings
            .iter()
            .any(|w| w.code == "outside_field" && w.active)
    );
    assert!((state.area_ha - 120.0 * 12.0 / 10_000.0).abs() < 1e-5);
}

#[test]
fn with_a_delay_each_section_lands_its_own_rate_at_its_boundary() {
    // 2.5 m/s with a 2 s delay: each section's rate goes out 5 m early and lands on the
    // boundary, so every stay starts at a boundary (or 5 m in at the pass start).
    let mut job = Job::new(boom_config(4, 2.0));
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(110.0, |_| 0.0);
    t.press(Key::PassEnd);
    feed(&mut job, &mut t);
    let columns = [1, 1, 2];
    for (section, n) in columns.into_iter().enumerate() {
        let stays: Vec<&Stay> = job
            .stays()
            .iter()
            .filter(|s| s.section == Some(section as u32))
            .collect();
        for m in 1..=3u32 {
            let rate = f64::from(100 * m + n);
            let landed = stays.iter().find(|s| s.rate == rate).map(|s| s.from_m);
            let boundary = if m == 1 { 5.0 } else { 40.0 * f64::from(m - 1) };
            assert!(
                landed.is_some_and(|at| (at - boundary).abs() < 0.5),
                "section {section}, cell {m}: landed at {landed:?}: {stays:?}"
            );
        }
        // Nothing of a cell's rate lands beyond its cell, bar half a sample's lead.
        for s in &stays {
            assert!(
                s.rate == f64::from(100 * s.m + s.n) || s.to_m - s.from_m < 0.5,
                "{s:?}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// One section as wide as the implement, over columns a whole number of implements
    /// wide (so its centre and its outer edge are in the same column), changes nothing:
    /// the same commands, the same record (its stays then carry section 0).
    #[test]
    fn one_section_changes_nothing(
        slips in proptest::collection::vec(-0.02f64..0.09, 4),
        columns_per_pass in 1u32..4,
        delayed in any::<bool>(),
        marks in any::<bool>(),
    ) {
        let delay = if delayed { 2.0 } else { 0.0 };
        let marks_m = if marks { vec![80.0, 160.0] } else { vec![] };
        let cell_width = WIDTH_M * f64::from(columns_per_pass);
        let run = |sections: &[f64]| {
            let mut config = grid_config(6, 2, cell_width, marks_m.clone(), Correction::NONE, Direction::Forward);
            config.implement = sectioned_implement(WIDTH_M, sections, delay);
            let mut job = Job::new(config);
            let mut t = Tractor::new();
            let mut seen = Vec::new();
            for (pass, slip) in slips.iter().enumerate() {
                t.press(Key::PassStart);
                for _ in 0..3 {
                    t.drive(80.0, |_| *slip);
                    t.press(Key::Marker);
                }
                t.press(Key::PassEnd);
                for input in t.inputs.drain(..) {
                    for e in job.feed(input) {
                        if let Event::RateChanged { rate } = e {
                            seen.push((pass, rate));
                        }
                    }
                    let s = job.state();
                    seen.push((pass, s.rate));
                    seen.push((pass, s.m.map_or(0.0, f64::from) + 0.001 * s.n.map_or(0.0, f64::from)));
                }
            }
            let stays: Vec<Stay> = job.stays().iter().map(|s| Stay { section: None, ..*s }).collect();
            (seen, stays, job.state().amount_kg)
        };
        let (seen, stays, amount) = run(&[]);
        let (seen_1, stays_1, amount_1) = run(&[WIDTH_M]);
        prop_assert_eq!(seen, seen_1);
        prop_assert_eq!(stays, stays_1);
        prop_assert_eq!(amount, amount_1);
    }
}

/// A row that ends inside the grid's last cell: a pass driven back starts at the row's
/// end, so its first cell is the part of the last cell the row holds, and every
/// boundary after it is where the grid has it.
#[test]
fn a_pass_driven_back_from_a_row_shorter_than_the_grid_meets_the_grids_boundaries() {
    let mut config = config(5, vec![], Correction::NONE, Direction::Reverse);
    config.accuracy.row_length_m = Some(185.0);
    let mut t = Tractor::new();
    t.press(Key::PassStart);
    t.drive(185.0, |_| 0.0);
    t.press(Key::PassEnd);
    let job = Job::replay(config, t.inputs);
    let stays = job.stays();
    let cells: Vec<u32> = stays.iter().map(|s| s.m).collect();
    assert_eq!(cells, [5, 4, 3, 2, 1], "{stays:?}");
    // Cell 5 runs from 160 m to the row's end at 185 m: 25 m into the pass; each cell
    // after it 40 m, to the start edge.
    let ends: Vec<f64> = stays.iter().map(|s| s.to_m).collect();
    for (end, expected) in ends.iter().zip([25.0, 65.0, 105.0, 145.0, 185.0]) {
        assert!((end - expected).abs() < 0.01, "{ends:?}");
    }
}
