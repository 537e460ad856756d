//! Throughput of the job state machine: how fast a job is recomputed from its log.
//!
//! The input is a ten-hour job at 10 Hz (360,000 samples) of the simulated tractor with
//! both of the study's sensors, on a 50 x 180-cell field; the target is 5 million samples
//! a second, which recomputes the whole job in under 100 ms. The same job with a meter
//! sensor and a catch test (`recompute_10h_10hz_meter`) holds the same target. Run with
//! `cargo bench -p wheelgrid-core --bench job`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use wheelgrid_core::correction::Correction;
use wheelgrid_core::grid::{FieldGrid, GridSpec};
use wheelgrid_core::job::{Input, Job, JobConfig};
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::odometry::{Implement, ImplementSpec, SectionSpec, SensorSpec};
use wheelgrid_core::prescription::Prescription;
use wheelgrid_core::simulate::{Drive, Simulator};
use wheelgrid_core::units::{Direction, PulseCount};

const TEN_HOURS_AT_10_HZ: usize = 360_000;

fn ten_hour_job() -> (JobConfig, Vec<Input>) {
    ten_hour_job_of(ImplementSpec::study())
}

fn ten_hour_job_of(spec: ImplementSpec) -> (JobConfig, Vec<Input>) {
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
        ..Drive::default()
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
        accuracy: Default::default(),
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
    // off rate, each commanded change timed. Its counts follow the ground at about
    // 200 pulses a second, a flow that changes with the cell's rate.
    let (mut config, wheel_inputs) = ten_hour_job();
    let mut spec = ImplementSpec::study();
    spec.sensors.push(SensorSpec::meter("meter"));
    config.implement = Implement::new(&spec).expect("valid implement");
    config.corrections.push(Correction::default());
    config.metering.kg_per_pulse = Some(0.005);
    let inputs = with_meter(&wheel_inputs);
    group.bench_function("recompute_10h_10hz_meter", |b| {
        b.iter(|| {
            let job = Job::replay(config.clone(), inputs.iter().copied());
            black_box(job.stays().len())
        })
    });
    group.finish();
}

/// `inputs` with a meter's count as the third sensor: pulses in proportion to the
/// encoder's, at a ratio that changes every few seconds.
fn with_meter(inputs: &[Input]) -> Vec<Input> {
    let (mut meter, mut last) = (0u32, None::<u32>);
    inputs
        .iter()
        .map(|&input| match input {
            Input::Sample(mut sample) => {
                if let Some(encoder) = sample.counts.0[0] {
                    let moved = last.map_or(0, |l| encoder.0.wrapping_sub(l));
                    last = Some(encoder.0);
                    let ratio = 3 + (sample.t_ms / 4_000) % 3;
                    meter = meter.wrapping_add(moved * ratio as u32 / 7);
                }
                sample.counts.0[2] = Some(PulseCount(meter));
                Input::Sample(sample)
            }
            Input::Boot => {
                (meter, last) = (0, None);
                input
            }
            other => other,
        })
        .collect()
}

criterion_group!(benches, recompute);
criterion_main!(benches);
