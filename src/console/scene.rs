//! `/scene`: the manipulator for Foxglove's 3D panel as `foxglove.SceneUpdate` (the SDK's
//! type), from the measured joints through the model's forward kinematics: the guides, each
//! arm (guide point A, elbow B, platform joint C) and the platform triangle; and the planned
//! platform path of a plan. Plane z = 0, frame `base`, metres.

use crate::model::{Manipulator, Workspace, assembled_pose, held_deltas, pose_of_joints};
use crate::plan::Plan;
use foxglove::messages::{
    Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3,
    line_primitive::Type,
};

/// The frame of every entity.
pub const FRAME: &str = "base";

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new(
        (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

fn point(p: [f64; 2]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: 0.0,
    }
}

fn identity() -> Pose {
    Pose {
        position: Some(Vector3::default()),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

fn line(kind: Type, points: Vec<Point3>, thickness_px: f64, rgba: [f64; 4]) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(identity()),
        thickness: thickness_px,
        scale_invariant: true,
        points,
        color: Some(Color {
            r: rgba[0],
            g: rgba[1],
            b: rgba[2],
            a: rgba[3],
        }),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn entity(id: &str, ns: u64, lines: Vec<LinePrimitive>) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(ns)),
        frame_id: FRAME.into(),
        id: id.into(),
        // Zero: shown until replaced by the next update of the same id.
        lifetime: None,
        frame_locked: false,
        lines,
        ..SceneEntity::default()
    }
}

/// The manipulator at measured joints `q` (theta1..3 rad, delta1..3 m) at `ns`, and its
/// platform pose; None where the joints do not assemble (the scene keeps the last pose that
/// did). `last` (the pose of the sample before) is tried first: one Newton run per sample.
pub fn manipulator_scene(
    m: &Manipulator,
    q: [f64; 6],
    last: Option<[f64; 3]>,
    ns: u64,
    ws: &mut Workspace,
) -> Option<(SceneUpdate, [f64; 3])> {
    let deltas = held_deltas(m, q);
    let preferred: Vec<[f64; 3]> = last.into_iter().collect();
    let x = assembled_pose(m, [q[0], q[1], q[2]], deltas, &preferred, ws).ok()?;
    let [l1, _] = m.link_lengths_m();
    let [lo, hi] = m.stroke_m();
    let mut guides = Vec::new();
    let mut arms = Vec::new();
    let mut platform = Vec::new();
    for i in 0..3 {
        guides.push(point(m.guide_point(i, lo)));
        guides.push(point(m.guide_point(i, hi)));
        let a = m.guide_point(i, deltas[i]);
        let (s, c) = q[i].sin_cos();
        let b = [a[0] + l1 * c, a[1] + l1 * s];
        let cj = m.platform_joint(i, &x);
        arms.push(line(
            Type::LineStrip,
            vec![point(a), point(b), point(cj)],
            4.0,
            [0.2, 0.6, 1.0, 1.0],
        ));
        platform.push(point(cj));
    }
    let mut lines = vec![line(Type::LineList, guides, 2.0, [0.6, 0.6, 0.6, 1.0])];
    lines.extend(arms);
    lines.push(line(Type::LineLoop, platform, 4.0, [1.0, 0.5, 0.1, 1.0]));
    let update = SceneUpdate {
        deletions: Vec::new(),
        entities: vec![entity("manipulator", ns, lines)],
    };
    Some((update, x))
}

/// The platform path `plan` predicts (the platform centre at each sample, by forward
/// kinematics of its joints), as entity `planned_path`.
pub fn planned_path_scene(m: &Manipulator, plan: &Plan, ns: u64) -> SceneUpdate {
    let t = &plan.trace;
    let mut ws = Workspace::new();
    // Each sample from the pose of the one before: one Newton run a sample (the session
    // computes this as the execution starts).
    let mut last: Option<[f64; 3]> = None;
    let mut points = Vec::with_capacity(t.t_s.len());
    for k in 0..t.t_s.len() {
        let (th, d) = (t.theta_rad[k], t.delta_m[k]);
        let x = match last {
            Some(l) => assembled_pose(m, th, d, &[l], &mut ws).ok(),
            None => pose_of_joints(m, [th[0], th[1], th[2], d[0], d[1], d[2]]).ok(),
        };
        if let Some(x) = x {
            points.push(point([x[0], x[1]]));
            last = Some(x);
        }
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![entity(
            "planned_path",
            ns,
            vec![line(Type::LineStrip, points, 2.0, [0.2, 0.9, 0.3, 1.0])],
        )],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_of_the_home_joints_closes_each_arm_on_the_platform_triangle() {
        let profile =
            crate::profile::Profile::load(std::path::Path::new("profiles/usp-3prrr.toml")).unwrap();
        let m = Manipulator::new(&profile, crate::model::UnlockSet::NONE);
        let x = crate::model::pose_guesses(&m)[0];
        let d = m.locked_delta_m();
        let mut ws = crate::model::Workspace::new();
        let pose = crate::model::PoseRates {
            x,
            ..Default::default()
        };
        let dr = crate::model::DeltaRates {
            delta_m: d,
            ..Default::default()
        };
        crate::model::inverse_kinematics(&m, &pose, &dr, &mut ws).unwrap();
        let q = [
            ws.chains[0].theta_rad(),
            ws.chains[1].theta_rad(),
            ws.chains[2].theta_rad(),
            d[0],
            d[1],
            d[2],
        ];
        let (s, pose) = manipulator_scene(&m, q, None, 5, &mut ws).unwrap();
        assert!((pose[0] - x[0]).abs() < 1e-9 && (pose[1] - x[1]).abs() < 1e-9);
        let e = &s.entities[0];
        assert_eq!((e.id.as_str(), e.frame_id.as_str()), ("manipulator", FRAME));
        // Guides, three arms, the platform.
        assert_eq!(e.lines.len(), 5);
        let tri = &e.lines[4].points;
        for (c, arm) in tri.iter().zip(&e.lines[1..4]) {
            let arm_end = arm.points[2];
            assert!((arm_end.x - c.x).abs() < 1e-9 && (arm_end.y - c.y).abs() < 1e-9);
            // The platform joints are h from the centre.
            let r = ((c.x - x[0]).powi(2) + (c.y - x[1]).powi(2)).sqrt();
            assert!((r - m.platform_radius_m()).abs() < 1e-9, "{r}");
            // The first link is l1 long.
            let a = arm.points[0];
            let b = arm.points[1];
            let l = ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt();
            assert!((l - m.link_lengths_m()[0]).abs() < 1e-9);
        }
    }
}
