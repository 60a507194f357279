//! The world and the robot composed into one model, checked before a step is taken, and
//! exported as one MJCF document.

use std::path::Path;

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_auxiliary::MjVfs;

use super::mjcf;
use crate::robot::RobotDescription;
use crate::scenario::Perturbation;

use super::error::*;

/// The largest world coordinate or size MuJoCo is handed, m.
pub(super) const MAX_WORLD_SIZE: f64 = 1e5;

/// That the compiled world holds numbers a physics can mean: every body's and geom's position,
/// orientation and size finite and within ±[`MAX_WORLD_SIZE`], every friction coefficient
/// finite and non-negative, the gravity finite. MuJoCo compiles `nan` and `1e300` without a
/// word, and the run then goes on in a world of NaN.
pub(super) fn check_world(model: &MjModel, path: &Path) -> Result<(), SimError> {
    let bad = |what: String| SimError::World {
        path: path.to_owned(),
        what,
    };
    let name = |kind: MjtObjBase, i: usize, what: &str| match model.id_to_name(kind, i) {
        Some(n) if !n.is_empty() => format!("{what} `{}`", crate::scenario::clip(n)),
        _ => format!("{what} #{i} (unnamed)"),
    };
    let finite = |v: &[f64], max: f64| v.iter().all(|x| x.is_finite() && x.abs() <= max);
    for (i, (pos, quat)) in model.body_pos().iter().zip(model.body_quat()).enumerate() {
        if !finite(pos, MAX_WORLD_SIZE) || !finite(quat, 1e6) {
            return Err(bad(format!(
                "{}: pos {pos:?}, quat {quat:?}: expected finite numbers, positions within \
                 ±{MAX_WORLD_SIZE:?} m",
                name(MjtObjBase::mjOBJ_BODY, i, "body")
            )));
        }
    }
    for g in 0..model.geom_pos().len() {
        let geom = || name(MjtObjBase::mjOBJ_GEOM, g, "geom");
        let (pos, quat, size) = (
            model.geom_pos()[g],
            model.geom_quat()[g],
            model.geom_size()[g],
        );
        if !finite(&pos, MAX_WORLD_SIZE) || !finite(&quat, 1e6) || !finite(&size, MAX_WORLD_SIZE) {
            return Err(bad(format!(
                "{}: pos {pos:?}, quat {quat:?}, size {size:?}: expected finite numbers, \
                 positions and sizes within ±{MAX_WORLD_SIZE:?} m",
                geom()
            )));
        }
        let friction = model.geom_friction()[g];
        if !friction
            .iter()
            .all(|f| f.is_finite() && (0.0..=1e3).contains(f))
        {
            return Err(bad(format!(
                "{}: friction {friction:?}: expected coefficients in [0, 1000]",
                geom()
            )));
        }
    }
    let gravity = model.opt().gravity;
    if !finite(&gravity, 1e3) {
        return Err(bad(format!(
            "<option gravity>: {gravity:?}: expected finite numbers within ±1000 m/s²"
        )));
    }
    Ok(())
}

/// The world at `world_path` with the robot `robot_xml` included, in a virtual file system: the
/// main file's name in it. The world alone must compile first.
pub(super) fn compose(world_path: &Path, robot_xml: &str, timestep: f64) -> Result<(MjVfs, String), SimError> {
    if let Ok(mut c) = MUJOCO_CONTEXT.lock() {
        *c = Some(world_path.to_owned());
    }
    let world_xml = std::fs::read(world_path).map_err(|cause| SimError::Io {
        path: world_path.to_owned(),
        cause,
    })?;
    // The composed model sits beside the world in MuJoCo's virtual file system, so the
    // world's own includes, meshes and textures resolve against its folder, as when it is
    // opened on its own.
    let absolute = std::path::absolute(world_path).map_err(|cause| SimError::Io {
        path: world_path.to_owned(),
        cause,
    })?;
    let dir = absolute.parent().unwrap_or(Path::new("/"));
    let world_name = absolute
        .file_name()
        .map_or_else(|| "world.xml".into(), |n| n.to_string_lossy().into_owned());
    let beside = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let (main_name, robot_name) = (beside("mjslam.main.xml"), beside("mjslam.robot.xml"));
    let main_xml = format!(
        r#"<mujoco model="mjslam">
  <include file="{}"/>
  <include file="mjslam.robot.xml"/>
  <option timestep="{timestep}" integrator="implicitfast"/>
</mujoco>"#,
        mjcf::xml_escape(&world_name)
    );
    let refused = |message: String| refused(world_path, message);
    // The world alone first: compiled from its own file, MuJoCo's messages keep that file's
    // line numbers (through the include below they would not).
    let world = MjModel::from_xml(world_path).map_err(|e| match e {
        MjModelError::LoadFailed(m) => refused(whole_message(world_path, None).unwrap_or(m)),
        other => refused(other.to_string()),
    })?;
    check_world(&world, world_path)?;
    let mut vfs = MjVfs::new();
    for (name, bytes) in [
        (beside(&world_name), world_xml.as_slice()),
        (robot_name, robot_xml.as_bytes()),
        (main_name.clone(), main_xml.as_bytes()),
    ] {
        vfs.add_from_buffer(&name, bytes)
            .map_err(|e| refused(e.to_string()))?;
    }
    Ok((vfs, main_name))
}

/// Writes the world at `world_path` with the robot in it as one standalone MJCF at `out`: the
/// world's and the robot's elements side by side in one `<mujoco>` root, exactly as the
/// simulator includes them ([`World::load`]), with the robot at `ring.start` and its lidar a
/// ring of MuJoCo `rangefinder` sensors ([`mjcf::robot_mjcf_with_rangefinders`]). The text is
/// copied, not re-written by MuJoCo's XML writer, which rounds numbers to 6 digits. Returns the
/// names of the world's glass geoms (group [`mjcf::GLASS_GEOM_GROUP`]): mjslam's lidar sees
/// through them, MuJoCo's rangefinders (which take every visible geom outside the lidar's body)
/// do not.
pub fn export_mjcf(
    world_path: &Path,
    robot: &RobotDescription,
    perturbation: &Perturbation,
    timestep: f64,
    ring: &mjcf::LidarRing,
    out: &Path,
) -> Result<Vec<String>, SimError> {
    let robot_xml = mjcf::robot_mjcf_with_rangefinders(robot, perturbation, ring);
    let (vfs, main_name) = compose(world_path, &robot_xml, timestep)?;
    let composed = MjModel::from_xml_vfs(&main_name, &vfs).map_err(|e| match e {
        MjModelError::LoadFailed(m) => refused(world_path, m),
        other => refused(world_path, other.to_string()),
    })?;
    let world_xml = std::fs::read_to_string(world_path).map_err(|cause| SimError::Io {
        path: world_path.to_owned(),
        cause,
    })?;
    let world_err = |what: String| SimError::World {
        path: world_path.to_owned(),
        what,
    };
    let world_inner = root_children(&world_xml).map_err(world_err)?;
    let robot_inner =
        root_children(&robot_xml).expect("the generated robot MJCF has a <mujoco> root");
    let xml = format!(
        "<mujoco model=\"mjslam\">\n  <!-- written by mjslam export-mjcf: the world, then the robot -->\n  {world_inner}\n  {robot_inner}\n  <option timestep=\"{timestep}\" integrator=\"implicitfast\"/>\n</mujoco>\n"
    );
    std::fs::write(out, xml).map_err(|cause| SimError::Io {
        path: out.to_owned(),
        cause,
    })?;
    // The file on its own must give the model the simulator steps.
    let alone = MjModel::from_xml(out).map_err(|e| {
        refused(
            out,
            format!(
                "the exported model does not compile on its own ({e}); a world's includes and \
                 asset files resolve against the folder of the file, so export beside the world \
                 (into {})",
                world_path.parent().unwrap_or(Path::new(".")).display()
            ),
        )
    })?;
    let sizes = |m: &MjModel| (m.qpos0().len(), m.geom_type().len(), m.sensor_type().len());
    if sizes(&alone) != sizes(&composed) {
        return Err(refused(
            out,
            format!(
                "the exported model differs from the simulator's (qpos, geoms, sensors: {:?} vs {:?})",
                sizes(&alone),
                sizes(&composed)
            ),
        ));
    }
    Ok((0..composed.geom_group().len())
        .filter(|&g| composed.geom_group()[g] as usize == mjcf::GLASS_GEOM_GROUP)
        .map(|g| {
            composed
                .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
                .map_or_else(|| format!("geom {g}"), str::to_owned)
        })
        .collect())
}

/// The text of an MJCF document's root's content (between `<mujoco …>` and `</mujoco>`).
pub(super) fn root_children(xml: &str) -> Result<&str, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("not XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "mujoco" {
        return Err(format!(
            "expected a <mujoco> root element, found <{}>",
            root.tag_name().name()
        ));
    }
    match (root.first_child(), root.last_child()) {
        (Some(first), Some(last)) => Ok(xml[first.range().start..last.range().end].trim()),
        _ => Ok(""),
    }
}
