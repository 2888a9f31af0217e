//! `deltactl model`: IK or FK, J, J̇, M, C q̇, G and the singularity measures at one pose.

use crate::EXIT_INVALID_INPUT;
use crate::args::triple;
use anyhow::Result;
use clap::Args;
use delta_robot::{Matrix3, Vector3};
use serde::Serialize;
use std::path::Path;
use std::process::ExitCode;

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("pose").required(true).args(["xyz", "q"])))]
pub struct ModelArgs {
    /// Platform centre X,Y,Z [m] (inverse kinematics runs).
    #[arg(long, value_parser = triple, allow_hyphen_values = true, value_name = "X,Y,Z")]
    xyz: Option<[f64; 3]>,
    /// Joint angles A,B,C [rad] (forward kinematics runs).
    #[arg(long, value_parser = triple, allow_hyphen_values = true, value_name = "A,B,C")]
    q: Option<[f64; 3]>,
    /// Joint rates A,B,C [rad/s] for J̇ and C q̇ (default 0,0,0).
    #[arg(long, value_parser = triple, allow_hyphen_values = true, value_name = "A,B,C")]
    qdot: Option<[f64; 3]>,
    /// One JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

/// The JSON document of `deltactl model --json`: SI units, matrices as arrays of rows.
#[derive(Serialize)]
struct ModelReport {
    q: [f64; 3],
    qdot: [f64; 3],
    xyz: [f64; 3],
    #[serde(rename = "J")]
    j: [[f64; 3]; 3],
    #[serde(rename = "Jdot")]
    jdot: [[f64; 3]; 3],
    #[serde(rename = "M")]
    m: [[f64; 3]; 3],
    #[serde(rename = "C_qdot")]
    c_qdot: [f64; 3],
    #[serde(rename = "G")]
    g: [f64; 3],
    #[serde(rename = "mu_I")]
    mu_i: f64,
    #[serde(rename = "mu_II")]
    mu_ii: f64,
    #[serde(rename = "cond_J")]
    cond_j: f64,
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)]))
}

pub fn run(config_path: &Path, args: &ModelArgs) -> Result<ExitCode> {
    // The error already names the file, key, value and allowed range.
    let config = delta_config::CellConfig::load(config_path)?;
    let model = config.model(0.0);
    let kin = model.kinematics();
    let qdot = Vector3::from(args.qdot.unwrap_or([0.0; 3]));
    let (q, xyz) = match (args.xyz, args.q) {
        (Some(xyz), _) => match kin.ik(&Vector3::from(xyz)) {
            Ok(q) => (q, Vector3::from(xyz)),
            Err(e) => return Ok(invalid(&format!("--xyz {}: {e}", join(&xyz)))),
        },
        (None, Some(q)) => match kin.fk(&Vector3::from(q)) {
            Ok(p) => (Vector3::from(q), p),
            Err(e) => return Ok(invalid(&format!("--q {}: {e}", join(&q)))),
        },
        (None, None) => unreachable!("clap requires --xyz or --q"),
    };
    let jac = match kin.terms_at(&q, &xyz) {
        Ok(j) => j,
        Err(e) => return Ok(invalid(&format!("pose q = {}: {e}", join(&q.into())))),
    };
    let terms = model.terms_from(&jac, &qdot);
    let sing = jac.singularity(kin.geometry());
    let report = ModelReport {
        q: q.into(),
        qdot: qdot.into(),
        xyz: xyz.into(),
        j: rows(&jac.jacobian()),
        jdot: rows(&jac.jdot(&qdot)),
        m: rows(&terms.mass),
        c_qdot: terms.coriolis_qdot.into(),
        g: terms.gravity.into(),
        mu_i: sing.mu_i,
        mu_ii: sing.mu_ii,
        cond_j: sing.cond_j,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn invalid(reason: &str) -> ExitCode {
    eprintln!("deltactl model: {reason}");
    ExitCode::from(EXIT_INVALID_INPUT)
}

fn join(v: &[f64; 3]) -> String {
    format!("{},{},{}", v[0], v[1], v[2])
}

fn print_table(r: &ModelReport) {
    // `+ 0.0` turns a negative zero into zero so the table does not print "-0.000000".
    let vec = |name: &str, unit: &str, v: &[f64; 3]| {
        println!(
            "{name:<28}{:>13.6} {:>13.6} {:>13.6}   {unit}",
            v[0] + 0.0,
            v[1] + 0.0,
            v[2] + 0.0
        );
    };
    let mat = |name: &str, unit: &str, m: &[[f64; 3]; 3]| {
        for (i, row) in m.iter().enumerate() {
            let label = if i == 0 { name } else { "" };
            let unit = if i == 0 { unit } else { "" };
            println!(
                "{label:<28}{:>13.6} {:>13.6} {:>13.6}   {unit}",
                row[0] + 0.0,
                row[1] + 0.0,
                row[2] + 0.0
            );
        }
    };
    vec("platform xyz", "m", &r.xyz);
    vec("joint angles q", "rad", &r.q);
    vec("joint rates qdot", "rad/s", &r.qdot);
    mat("J = dP/dq", "m/rad", &r.j);
    mat("Jdot", "m/(rad s)", &r.jdot);
    mat("M (mass matrix)", "kg m^2", &r.m);
    vec("C(q,qdot) qdot", "N m", &r.c_qdot);
    vec("G (gravity torque)", "N m", &r.g);
    println!("{:<28}{:>13.6}", "mu_I (serial)", r.mu_i);
    println!("{:<28}{:>13.6}", "mu_II (parallel)", r.mu_ii);
    println!("{:<28}{:>13.6}", "cond(J)", r.cond_j);
}
