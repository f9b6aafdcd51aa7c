use space_sim::plant::JointPlant;
use space_core::{Arm, Vec6};
use space_sim::robots::{self, ArmSpec, PlantKind};
use space_sim::HardwareUnit;

fn alpha<A: Arm>(mk: &dyn Fn() -> A, step: f64) -> [f64; 3] {
    let mut out = [0.0; 3];
    for axis in 0..3 {
        let mut arm = mk();
        let mut u = Vec6::zeros();
        u[axis] = if axis == 2 { -step } else { step };
        let mut sum = 0.0;
        for k in 0..6 {
            let p = arm.tcp_to_base();
            let t = arm.step(&u, 0.0).unwrap();
            if k >= 2 {
                sum += (t.tcp_to_base.position[axis] - p.position[axis]) / u[axis];
            }
        }
        out[axis] = sum / 4.0;
    }
    out
}

fn main() {
    let spec = ArmSpec::default().with_plant(PlantKind::Rapier);
    let f = robots::fr3(&spec).unwrap();
    let u = robots::ur5(&spec).unwrap();
    let pf = f.tcp_to_base();
    let pu = u.tcp_to_base();
    println!("fr3 home {:?}\n{}", pf.position, pf.rotation.to_rotation_matrix().matrix());
    println!("ur5 home {:?}\n{}", pu.position, pu.rotation.to_rotation_matrix().matrix());
    for s in [0.01, 0.04] {
        println!("fr3 u1 step {s}: {:?}", alpha(&|| robots::fr3(&spec).unwrap(), s));
        println!("ur5 u1 step {s}: {:?}", alpha(&|| robots::ur5(&spec).unwrap(), s));
    }
    use space_sim::tasks::start;
    for (name, p) in [("nominal", start::nominal_start()), ("e0", start::eval_start(0)), ("e3", start::eval_start(3))] {
        let mut f = robots::fr3(&spec).unwrap();
        let mut u = robots::ur5(&spec).unwrap();
        f.reset_to(&p).unwrap();
        u.reset_to(&p).unwrap();
        println!("{name} fr3 q {:?}", f.plant().q().as_slice());
        println!("{name} ur5 q {:?}", u.plant().q().as_slice());
        for s in [0.01, 0.04] {
            println!("{name} fr3 step {s}: {:?}", alpha(&|| { let mut a = robots::fr3(&spec).unwrap(); a.reset_to(&p).unwrap(); a }, s));
            println!("{name} ur5 step {s}: {:?}", alpha(&|| { let mut a = robots::ur5(&spec).unwrap(); a.reset_to(&p).unwrap(); a }, s));
        }
    }
    let low = space_core::Pose::new(nalgebra::Vector3::new(0.5, -0.15, 0.06), space_sim::arm::tool_down());
    for s in [0.01, 0.04] {
        println!("low fr3 step {s}: {:?}", alpha(&|| { let mut a = robots::fr3(&spec).unwrap(); a.reset_to(&low).unwrap(); a }, s));
        println!("low ur5 step {s}: {:?}", alpha(&|| { let mut a = robots::ur5(&spec).unwrap(); a.reset_to(&low).unwrap(); a }, s));
    }
    let s2 = spec.clone().with_unit(HardwareUnit::fr3_unit_2());
    let mut a = robots::fr3(&s2).unwrap();
    let p0 = a.tcp_to_base().position;
    for _ in 0..15 { a.step(&Vec6::zeros(), 0.0).unwrap(); }
    println!("fr3 u2 drift over 1 s zero cmd: {:?}", a.tcp_to_base().position - p0);
    println!("fr3 u2 step 0.01: {:?}", alpha(&|| robots::fr3(&s2).unwrap(), 0.01));
}
