//! The model terms beyond the paper (revolute friction, rotor inertia) and the simulated
//! plant's own values: `[sim.plant]` overrides keys of `[inertia]` and `[friction]` for the
//! plant only; the planning profile keeps its own.

use pkmctl::profile::Profile;
use std::path::Path;

fn shipped() -> String {
    std::fs::read_to_string("profiles/usp-3prrr.toml").unwrap()
}

#[test]
fn sim_plant_overrides_the_plant_only() {
    let src = format!(
        "{}\n[sim.plant]\nlink2_mass_kg = 0.684\nprismatic_viscous_n_s_per_m = 1800.0\nrevolute_coulomb_nm = 0.01\nmotor_rotor_inertia_kg_m2 = 8.3e-5\n",
        shipped()
    );
    let p = Profile::parse(&src, Path::new("plant.toml")).unwrap();
    assert_eq!(p.inertia.link2_mass_kg, 0.57);
    assert_eq!(p.friction.prismatic_viscous_n_s_per_m, 1200.0);
    assert_eq!(p.friction.revolute_coulomb_nm, 0.0);
    assert_eq!(p.inertia.motor_rotor_inertia_kg_m2, 0.0);
    let plant = p.plant_profile();
    assert_eq!(plant.inertia.link2_mass_kg, 0.684);
    assert_eq!(plant.friction.prismatic_viscous_n_s_per_m, 1800.0);
    assert_eq!(plant.friction.revolute_coulomb_nm, 0.01);
    assert_eq!(plant.inertia.motor_rotor_inertia_kg_m2, 8.3e-5);
    // Everything else is the profile's.
    assert_eq!(plant.inertia.link1_mass_kg, p.inertia.link1_mass_kg);
    assert_eq!(plant.geometry, p.geometry);
    // Without the table the plant is the profile.
    let q = Profile::parse(&shipped(), Path::new("p.toml")).unwrap();
    assert_eq!(q.plant_profile(), q);
}

#[test]
fn a_bad_sim_plant_value_names_its_key() {
    let src = format!("{}\n[sim.plant]\nlink2_mass_kg = -0.5\n", shipped());
    let e = Profile::parse(&src, Path::new("plant.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("field `sim.plant.link2_mass_kg`"), "{e}");
    let src = shipped().replace(
        "prismatic_viscous_n_s_per_m = 1200.0",
        "prismatic_viscous_n_s_per_m = 1200.0\nrevolute_coulomb_nm = -0.1",
    );
    let e = Profile::parse(&src, Path::new("f.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("field `friction.revolute_coulomb_nm`"), "{e}");
}
