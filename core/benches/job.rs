//! Throughput of the job state machine: how fast a job is recomputed from its log.
//!
//! The input is a ten-hour job at 10 Hz (360,000 samples) of the simulated tractor with
//! both of the study's sensors, on a 50 x 180-cell field; the target is 5 million samples
//! a second, which recomputes the whole job in under 100 ms. The same job with a meter
//! sensor and a catch test (`recompute_10h_10hz_meter`) holds the same target, and so
//! does the same job over a field with marks every 100 m and its row length
//! (`recompute_10h_10hz_profile`: every pass re-anchored five times, its slip learned into
//! the profile and every sample reckoned through it). Run with
//! `cargo bench -p wheelgrid-core --bench job`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{Accuracy, Input, Job, JobConfig};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SectionSpec, SensorSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::meter::{Flow, MeterDrive, MeterSpec};
use wheelgrid_core::simulate::{Drive, Simulator, SlipField};
use wheelgrid_core::units::Direction;

const TEN_HOURS_AT_10_HZ: usize = 360_000;
/// The product a meter pulse stands for, kg.
const KG_PER_PULSE: f64 = 0.005;

fn ten_hour_job() -> (JobConfig, Vec<Input>) {
    ten_hour_job_of(ImplementSpec::study())
}

fn ten_hour_job_of(spec: ImplementSpec) -> (JobConfig, Vec<Input>) {
    ten_hour_job_with(spec, Drive::default(), Accuracy::default())
}

/// The ten-hour job over a field whose 495 m rows carry a mark every 100 m, its slip
/// varying along the row: the driver presses each mark within 0.3 m and `pass_end`
/// within 0.5 m of the row's end.
fn ten_hour_job_with_marks() -> (JobConfig, Vec<Input>) {
    let marks_m = vec![100.0, 200.0, 300.0, 400.0];
    let drive = Drive {
        slip_field: Some(SlipField {
            amplitude: 0.01,
            wavelengths_m: (250.0, 1500.0),
            drift_per_pass: 0.15,
        }),
        marks_m: marks_m.clone(),
        mark_error_m: 0.3,
        pass_end_error_m: 0.5,
        ..Drive::default()
    };
    let accuracy = Accuracy {
        marks_m,
        row_length_m: Some(495.0),
        ..Accuracy::default()
    };
    ten_hour_job_with(ImplementSpec::study(), drive, accuracy)
}

fn ten_hour_job_with(
    spec: ImplementSpec,
    drive: Drive,
    accuracy: Accuracy,
) -> (JobConfig, Vec<Input>) {
    let grid = FieldGrid::new(GridSpec {
        cell_length_m: 10.0,
        cell_width_m: 3.6,
        lean_deg: 0.0,
        cells_along: 50,
        cells_across: 200,
    })
    .expect("valid grid");
    let implement = Implement::new(&spec).expect("valid implement");
    let cells: Vec<_> = grid
        .cells()
        .map(|c| (c, 100.0 + f64::from((c.m * 7 + c.n * 13) % 90)))
        .collect();
    let prescription = Prescription::from_cells(&grid, "kg/ha", 150.0, cells, DEFAULT_MAX_RATE)
        .expect("valid prescription");
    let drive = Drive {
        passes: 200,
        pass_length_m: 495.0,
        ..drive
    };
    let mut samples = 0;
    let inputs: Vec<Input> = Simulator::new(&implement, drive)
        .map(|step| step.input())
        .take_while(|i| {
            samples += usize::from(matches!(i, Input::Sample(_)));
            samples <= TEN_HOURS_AT_10_HZ
        })
        .collect();
    let config = JobConfig {
        grid,
        implement,
        prescription: prescription.into(),
        corrections: vec![Correction::Coefficient(0.038); 2],
        start_direction: Direction::Forward,
        max_rate: DEFAULT_MAX_RATE,
        metering: Default::default(),
        accuracy,
    };
    (config, inputs)
}

fn recompute(c: &mut Criterion) {
    let (config, inputs) = ten_hour_job();
    let mut group = c.benchmark_group("job");
    group.throughput(Throughput::Elements(inputs.len() as u64));
    group.sample_size(20);
    group.bench_function("recompute_10h_10hz", |b| {
        b.iter(|| {
            let job = Job::replay(config.clone(), inputs.iter().copied());
            black_box(job.stays().len())
        })
    });
    // The heaviest job: twelve sections, each commanded ahead for a 2 s delay and each
    // with its own record.
    let (config, inputs) = ten_hour_job_of(ImplementSpec {
        metering_delay_s: 2.0,
        sections: vec![SectionSpec { width_m: 0.3 }; 12],
        ..ImplementSpec::study()
    });
    group.bench_function("recompute_10h_10hz_12_sections_2s_delay", |b| {
        b.iter(|| {
            let job = Job::replay(config.clone(), inputs.iter().copied());
            black_box(job.stays().len())
        })
    });
    // With a meter and a catch test: every stay measured, the last 5 m watched for an
    // off rate, each commanded change timed.
    let (mut config, wheel_inputs) = ten_hour_job();
    let inputs = with_meter(&config, &wheel_inputs);
    let mut spec = ImplementSpec::study();
    spec.sensors.push(SensorSpec::meter("meter"));
    config.implement = Implement::new(&spec).expect("valid implement");
    config.corrections.push(Correction::default());
    config.metering.kg_per_pulse = Some(KG_PER_PULSE);
    group.bench_function("recompute_10h_10hz_meter", |b| {
        b.iter(|| {
            let job = Job::replay(config.clone(), inputs.iter().copied());
            black_box(job.stays().len())
        })
    });
    // Re-anchored at every mark and the row's end, the slip learned into the profile and
    // every sample reckoned through it.
    let (config, inputs) = ten_hour_job_with_marks();
    group.bench_function("recompute_10h_10hz_profile", |b| {
        b.iter(|| {
            let job = Job::replay(config.clone(), inputs.iter().copied());
            black_box(job.stays().len())
        })
    });
    group.finish();
}

/// `inputs` with a meter's count as the third sensor: the simulated metering drive
/// (1.5 s dead time, 0.8 s lag, its few percent of wander) following the flow the job
/// without a meter commands, as a controller's drive follows its commands.
fn with_meter(config: &JobConfig, inputs: &[Input]) -> Vec<Input> {
    let mut job = Job::new(config.clone());
    let spec = MeterSpec {
        kg_per_pulse: KG_PER_PULSE,
        ..MeterSpec::default()
    };
    let mut drive = MeterDrive::new(spec).expect("a drive");
    inputs
        .iter()
        .map(|&input| {
            let input = match input {
                Input::Sample(mut sample) => {
                    sample.counts.0[2] = Some(drive.advance(sample.t_ms));
                    Input::Sample(sample)
                }
                other => other,
            };
            job.feed(input);
            let t_ms = match input {
                Input::Sample(s) => s.t_ms,
                Input::Key(k) => k.t_ms,
                Input::Boot => 0,
            };
            drive.command(t_ms, Flow::kg_per_min(job.state().flow_kg_min));
            input
        })
        .collect()
}

criterion_group!(benches, recompute);
criterion_main!(benches);
