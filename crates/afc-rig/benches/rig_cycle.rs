//! What the rig adds to each control period: the supervisor's checks, and one
//! IIO sysfs cycle (12 channel reads, 6 valve writes; 18 reads with the
//! supply transducers; the same through the runner's `afc::Reading::read`)
//! on a file tree.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use hal_linux::gpio::MockLine;
use hal_linux::iio::IioRig;
use hal_traits::{LEGS, LegSensors, SensorFrame, ValveCommand, ValveOutputs};
use rig_config::RigConfig;
use rig_loop::supervisor::Supervisor;
use rig_loop::supervisor::tests_support::{self, Observation};
use std::hint::black_box;

/// Period `k` of a slow heave in which every reading changes (as live ones
/// do), so no check trips and all of them run.
fn moving(k: u64) -> Observation {
    let t = k as f64 * 1e-3;
    let mut o = Observation::at_rest(1.3 + 0.1 * (3.0 * t).sin());
    for (i, v) in o.raw.lvdt_v.iter_mut().enumerate() {
        *v += 1e-4 * ((k * 7 + i as u64 * 3) % 11) as f64;
    }
    o.leg_length_m = o.raw.lvdt_v.map(|v| 0.03 * v + 1.3);
    o.desired_length_m = Some(o.leg_length_m);
    o.tick.index = k;
    o
}

fn supervisor(c: &mut Criterion) {
    let mut limits = tests_support::limits();
    limits.supply_range_pa = Some([70e5, 160e5]);
    let mut s = Supervisor::new(limits, 0.001);
    let mut k = 0u64;
    // The period's reading is built outside the timed part (`iter_batched_ref`,
    // the routine borrows it: no copy of the reading is timed either):
    // the figure is the check's alone.
    c.bench_function("supervisor_check", |b| {
        b.iter_batched_ref(
            || {
                k += 1;
                let mut o = moving(k);
                o.raw.supply_pa = Some([100e5 + (k % 5) as f64; LEGS]);
                let d = o.demand();
                (o, d)
            },
            |(o, d)| {
                let ok = s.check(black_box(&o.reading), d).is_ok();
                assert!(ok, "the bench's observation tripped the supervisor");
                black_box(ok)
            },
            BatchSize::SmallInput,
        )
    });
}

fn supervisor_with_supply_residual(c: &mut Criterion) {
    // A rig without supply transducers: the force residual runs too.
    let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
    let params = hydraulic_model::load_params(format!("{configs}/hydraulics.toml")).unwrap();
    let mut s = Supervisor::new(tests_support::limits(), 0.001).with_hydraulics(params);
    assert!(s.supply_residual_active());
    let mut k = 0u64;
    c.bench_function("supervisor_check_with_supply_residual", |b| {
        b.iter_batched_ref(
            || {
                k += 1;
                let mut o = moving(k);
                o.leg_force_n = [400.0; LEGS];
                o.last_command_v = [(3e-3 * k as f64).cos(); LEGS];
                let d = o.demand();
                (o, d)
            },
            |(o, d)| black_box(s.check(black_box(&o.reading), d).is_ok()),
            BatchSize::SmallInput,
        )
    });
}

fn iio_cycle(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
    let shipped = std::fs::read_to_string(format!("{configs}/rig.toml")).unwrap();
    let text = afc_rig::simtree::hil_rig_toml(
        &shipped,
        &dir.path().join("sys"),
        std::path::Path::new(&format!("{configs}/calibration.toml")),
    )
    .unwrap();
    let cfg = RigConfig::from_str(&text, &dir.path().join("rig.toml")).unwrap();
    let sim = hal_sim::SimRig::from_config_dir(configs, None).unwrap();
    let _server = afc_rig::simtree::SimServer::new(sim, &cfg).unwrap();
    let open = |cfg: &RigConfig| {
        IioRig::open_with_lines(cfg, Box::new(MockLine::default()), None).unwrap()
    };
    let cmd = ValveCommand::new([1.0, -1.0, 0.5, -0.5, 0.25, -0.25]).unwrap();
    let mut frame = SensorFrame::default();
    // A rig without the supply transducers: the LVDT and Hall channels.
    let mut bare = open(&RigConfig {
        supply_pressure: None,
        ..cfg.clone()
    });
    c.bench_function("iio_cycle_12_reads_6_writes", |b| {
        b.iter(|| {
            bare.read(&mut frame).unwrap();
            bare.write_valves(black_box(&cmd)).unwrap();
            black_box((frame.lvdt_v[0], frame.hall_a[0]))
        })
    });
    // With the six supply transducers of the shipped rig.toml.
    let mut rig = open(&cfg);
    c.bench_function("iio_cycle_18_reads_6_writes", |b| {
        b.iter(|| {
            rig.read(&mut frame).unwrap();
            rig.write_valves(black_box(&cmd)).unwrap();
            black_box((frame.lvdt_v[0], frame.hall_a[0], frame.supply_pa))
        })
    });
    // The runner's read of a period: the same 18 reads through
    // `afc::Reading::read` (calibrated, checked for non-finite values once).
    let cal = afc::Calibration::load(format!("{configs}/calibration.toml")).unwrap();
    let settings = rig_loop::calibration_check::sensing_settings(&cal);
    let mut r = afc::Reading::default();
    c.bench_function("iio_reading_18_reads_6_writes", |b| {
        b.iter(|| {
            r.read(&mut rig, &settings).unwrap();
            rig.write_valves(black_box(&cmd)).unwrap();
            black_box(r.leg_length_m[0])
        })
    });
}

criterion_group!(
    benches,
    supervisor,
    supervisor_with_supply_residual,
    iio_cycle
);
criterion_main!(benches);
