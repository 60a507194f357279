use std::path::{Path, PathBuf};

use mujoco_rs::prelude::*;

use super::mjcf::{self, ROBOT_GEOM_GROUP};
use crate::geometry::{Pose2, wrap_angle};
use crate::msg::WheelCommand;
use crate::robot::RobotDescription;
use crate::scenario::Perturbation;
use crate::truth::{BeamTruth, GroundTruth, TrueFace};

use super::compose::*;
use super::error::*;

/// A world with the robot in it, ready to step.
pub struct World {
    data: MjData<Box<MjModel>>,
    timestep_ns: u64,
    step_count: u64,
    base_qpos: usize,
    wheel_qpos: [usize; 2],
    motors: [usize; 2],
    lidar_offset: [f64; 3],
    lidar_yaw: f64,
    ray_groups: [u8; 6],
    /// The geoms a lidar ray can hit, for [`World::cast_rays`]'s own culling; `None` when one
    /// of them is not a primitive (a mesh, height field or SDF), and MuJoCo's `mj_multiRay`
    /// casts instead.
    fan: Option<Vec<FanGeom>>,
    /// The bearings of the last cast and each one's direction in the lidar's frame
    /// (cos, sin), kept for the next cast of the same bearings (every scan's).
    beams: (Vec<f64>, Vec<(f64, f64)>),
    /// sensordata addresses of the IMU's gyro and accelerometer, when the robot has one.
    imu_adr: Option<[usize; 2]>,
    /// The base's orientation at the IMU's last reading, and when.
    last_orientation: Option<(u64, nalgebra::UnitQuaternion<f64>)>,
    path: PathBuf,
}

/// A geom a lidar ray can hit (what `mj_multiRay` would not eliminate up front).
#[derive(Debug, Clone, Copy)]
pub(super) struct FanGeom {
    id: usize,
    kind: MjtGeomBase,
    /// Its bounding sphere's radius about `geom_xpos` (MuJoCo's `geom_rbound`); a plane's does
    /// not bound it (a plane is culled by its normal).
    rbound: f64,
    /// Whether `mj_multiRay` drops it beyond `cutoff + rbound` (a body with a bounding volume).
    cut_off: bool,
}

/// The geoms of `model` a lidar ray can hit, as `mj_multiRay` decides it (MuJoCo's
/// `ray_eliminate`, with no body excluded and static geoms included): not in a group that
/// `groups` leaves out (planes and height fields are never left out by group), and visible
/// (alpha not 0, of the geom's own colour or of its material). `None` when one of them is not
/// a primitive MuJoCo's `mju_rayGeom` intersects.
pub(super) fn fan_geoms(model: &MjModel, groups: &[u8; 6]) -> Option<Vec<FanGeom>> {
    let mut fan = Vec::new();
    for g in 0..model.geom_type().len() {
        let kind = model.geom_type()[g];
        let invisible = match usize::try_from(model.geom_matid()[g]) {
            Ok(mat) => model.mat_rgba()[mat][3] == 0.0,
            Err(_) => model.geom_rgba()[g][3] == 0.0,
        };
        let by_group = !matches!(kind, MjtGeomBase::mjGEOM_PLANE | MjtGeomBase::mjGEOM_HFIELD)
            && groups[model.geom_group()[g].clamp(0, groups.len() as i32 - 1) as usize] == 0;
        if invisible || by_group {
            continue;
        }
        if !matches!(
            kind,
            MjtGeomBase::mjGEOM_PLANE
                | MjtGeomBase::mjGEOM_SPHERE
                | MjtGeomBase::mjGEOM_CAPSULE
                | MjtGeomBase::mjGEOM_ELLIPSOID
                | MjtGeomBase::mjGEOM_CYLINDER
                | MjtGeomBase::mjGEOM_BOX
        ) {
            return None;
        }
        let body = model.geom_bodyid()[g] as usize;
        fan.push(FanGeom {
            id: g,
            kind,
            rbound: model.geom_rbound()[g],
            cut_off: model.body_bvhadr()[body] != -1,
        });
    }
    Some(fan)
}

impl World {
    /// Loads `world_path` (an MJCF file holding the environment) and puts the robot generated
    /// from `robot` into it, at `start`, with a physics step of `timestep` seconds.
    #[cfg(feature = "internals")]
    pub fn load(
        world_path: &Path,
        robot: &RobotDescription,
        perturbation: &Perturbation,
        timestep: f64,
        start: Pose2,
    ) -> Result<Self, SimError> {
        Self::load_with_imu(world_path, robot, perturbation, timestep, start, None)
    }

    /// [`Self::load`], the robot carrying an IMU at `imu` (m, in the base frame) when given
    /// ([`mjcf::robot_mjcf_with_imu`]; read with [`Self::imu`]).
    pub fn load_with_imu(
        world_path: &Path,
        robot: &RobotDescription,
        perturbation: &Perturbation,
        timestep: f64,
        start: Pose2,
        imu: Option<[f64; 3]>,
    ) -> Result<Self, SimError> {
        let robot_xml = match imu {
            Some(at) => mjcf::robot_mjcf_with_imu(robot, perturbation, at),
            None => mjcf::robot_mjcf(robot, perturbation),
        };
        let (vfs, main_name) = compose(world_path, &robot_xml, timestep)?;
        let model = MjModel::from_xml_vfs(&main_name, &vfs).map_err(|e| match e {
            MjModelError::LoadFailed(m) => refused(
                world_path,
                whole_message(main_name.as_ref(), Some(&vfs)).unwrap_or(m),
            ),
            other => refused(world_path, other.to_string()),
        })?;

        let path = world_path.to_owned();
        let world_err = |what: String| SimError::World {
            path: path.clone(),
            what,
        };
        if let Some(g) = model
            .geom_group()
            .iter()
            .zip(model.geom_bodyid())
            .position(|(g, b)| {
                *g as usize == ROBOT_GEOM_GROUP && model.body_rootid()[*b as usize] == 0
            })
        {
            let name = model
                .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
                .unwrap_or("(unnamed)");
            return Err(world_err(format!(
                "geom `{name}` uses group {ROBOT_GEOM_GROUP}, which is reserved for the robot"
            )));
        }
        let id = |kind: MjtObjBase, name: &str| {
            model.name_to_id(kind, name).ok_or_else(|| {
                world_err(format!(
                    "the composed model lacks the robot's `{name}` (a name clash?)"
                ))
            })
        };
        let qpos_of = |name: &str| -> Result<usize, SimError> {
            Ok(model.jnt_qposadr()[id(MjtObjBase::mjOBJ_JOINT, name)?] as usize)
        };
        let base_qpos = qpos_of(mjcf::BASE_JOINT)?;
        let wheel_qpos = [
            qpos_of(mjcf::LEFT_WHEEL_JOINT)?,
            qpos_of(mjcf::RIGHT_WHEEL_JOINT)?,
        ];
        let motors = [
            id(MjtObjBase::mjOBJ_ACTUATOR, mjcf::LEFT_MOTOR)?,
            id(MjtObjBase::mjOBJ_ACTUATOR, mjcf::RIGHT_MOTOR)?,
        ];
        let timestep_ns = (timestep * 1e9).round() as u64;
        let imu_adr = match imu {
            Some(_) => {
                let adr = |name: &str| -> Result<usize, SimError> {
                    Ok(model.sensor_adr()[id(MjtObjBase::mjOBJ_SENSOR, name)?] as usize)
                };
                Some([adr(mjcf::IMU_GYRO)?, adr(mjcf::IMU_ACCELEROMETER)?])
            }
            None => None,
        };

        let mut ray_groups = [1u8; 6];
        ray_groups[ROBOT_GEOM_GROUP] = 0;
        // Glass: the lidar sees through it (to what is behind, or nothing).
        ray_groups[mjcf::GLASS_GEOM_GROUP] = 0;
        let fan = fan_geoms(&model, &ray_groups);
        let mut data = MjData::new(Box::new(model));
        {
            let q = &mut data.qpos_mut()[base_qpos..base_qpos + 7];
            q[0] = start.x;
            q[1] = start.y;
            q[3] = (start.theta / 2.0).cos();
            q[6] = (start.theta / 2.0).sin();
        }
        data.forward();
        Ok(Self {
            data,
            timestep_ns,
            step_count: 0,
            base_qpos,
            wheel_qpos,
            motors,
            lidar_offset: robot.lidar_position,
            lidar_yaw: robot.lidar_yaw,
            ray_groups,
            fan,
            beams: Default::default(),
            imu_adr,
            last_orientation: None,
            path,
        })
    }

    /// The IMU's true readings now: angular velocity (rad/s) and specific force (m/s², +g up
    /// at rest) in the IMU's frame. The gyro reads the mean angular velocity since its last
    /// reading: the base's rotation between the two instants (its orientation in the state)
    /// over their interval — what a MEMS IMU's decimation filter gives, and what its delta-angle
    /// output is; at the first reading, MuJoCo's `gyro` now. The accelerometer is MuJoCo's
    /// `accelerometer` as the last step computed it (in its forward pass, before it integrated:
    /// one physics step of latency). MuJoCo's sensors are a step behind, and a rate sampled
    /// every other step does not integrate to the path the steps took: at a turn's start the
    /// two differ by a step's worth of rotation (~2 mrad at 1 rad/s), above a gyro-aided
    /// filter's σ. `None` without an IMU.
    pub fn imu_truth(&mut self) -> Option<([f64; 3], [f64; 3])> {
        let [g, a] = self.imu_adr?;
        let q = &self.data.qpos()[self.base_qpos + 3..self.base_qpos + 7];
        let now = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[0], q[1], q[2], q[3],
        ));
        let d = self.data.sensordata();
        let rate = match self.last_orientation.replace((self.time_ns(), now)) {
            Some((then_ns, then)) if self.time_ns() > then_ns => {
                let dt = (self.time_ns() - then_ns) as f64 * 1e-9;
                let turn = (then.inverse() * now).scaled_axis() / dt;
                [turn.x, turn.y, turn.z]
            }
            _ => [d[g], d[g + 1], d[g + 2]],
        };
        Some((rate, [d[a], d[a + 1], d[a + 2]]))
    }
    /// The compiled model (for inspection).
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The world file this was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Physics step, ns.
    pub fn timestep_ns(&self) -> u64 {
        self.timestep_ns
    }

    /// Simulated time, ns (an integer count of steps, free of float drift).
    pub fn time_ns(&self) -> u64 {
        self.step_count * self.timestep_ns
    }

    /// Sets the wheel angular-velocity commands (held until the next call).
    pub fn set_command(&mut self, cmd: WheelCommand) {
        let ctrl = self.data.ctrl_mut();
        ctrl[self.motors[0]] = cmd.left;
        ctrl[self.motors[1]] = cmd.right;
    }

    /// Advances physics by one step.
    pub fn step(&mut self) {
        self.data.step();
        self.step_count += 1;
    }

    /// Ground truth read from the state after the last step (qpos only, which `step()` leaves
    /// already integrated, unlike body poses and sensor data that are one stage behind).
    pub fn truth(&self) -> GroundTruth {
        let qpos = self.data.qpos();
        let q = &qpos[self.base_qpos..self.base_qpos + 7];
        let (w, x, y, z) = (q[3], q[4], q[5], q[6]);
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        let norm2 = w * w + x * x + y * y + z * z;
        let cos_tilt = (1.0 - 2.0 * (x * x + y * y) / norm2).clamp(-1.0, 1.0);
        GroundTruth {
            stamp_ns: self.time_ns(),
            pose: Pose2::new(q[0], q[1], wrap_angle(yaw)),
            z: q[2],
            tilt: cos_tilt.acos(),
            wheel_angles: [qpos[self.wheel_qpos[0]], qpos[self.wheel_qpos[1]]],
        }
    }

    /// True if any position or velocity is NaN or infinite.
    pub fn diverged(&self) -> bool {
        self.data
            .qpos()
            .iter()
            .chain(self.data.qvel())
            .any(|v| !v.is_finite())
    }

    /// MuJoCo's warnings raised so far, as (kind, count), e.g. `mjWARN_BADQACC`.
    pub fn warnings(&self) -> Vec<(String, i32)> {
        self.data
            .warning()
            .iter()
            .enumerate()
            .filter(|(_, w)| w.number > 0)
            .map(|(i, w)| (warning_name(i).to_owned(), w.number))
            .collect()
    }

    /// The lidar's world position and rotation (row-major 3×3) from the base pose in qpos.
    pub(super) fn lidar_frame(&self) -> ([f64; 3], [[f64; 3]; 3]) {
        self.lidar_frame_of(&self.base_pose())
    }

    /// The robot base's free-joint coordinates: position, then orientation quaternion (w, x, y,
    /// z), as MuJoCo keeps them.
    pub fn base_pose(&self) -> [f64; 7] {
        let q = &self.data.qpos()[self.base_qpos..self.base_qpos + 7];
        std::array::from_fn(|i| q[i])
    }

    fn lidar_frame_of(&self, q: &[f64; 7]) -> ([f64; 3], [[f64; 3]; 3]) {
        let r = quat_to_mat([q[3], q[4], q[5], q[6]]);
        let o = self.lidar_offset;
        let pos = [0, 1, 2].map(|i| q[i] + r[i][0] * o[0] + r[i][1] * o[1] + r[i][2] * o[2]);
        (pos, r)
    }

    /// Casts one ray per bearing (rad, in the lidar frame) in the lidar's scan plane, ignoring
    /// the robot's own geoms, and reports hits up to `max_range` metres.
    ///
    /// The world's geoms are static, so their poses are current; the robot's are excluded, so
    /// no kinematics pass is needed before casting.
    pub fn cast_rays(&mut self, bearings: &[f64], max_range: f64) -> Vec<BeamTruth> {
        let frame = self.lidar_frame();
        self.cast_rays_from(frame, bearings, max_range)
    }

    fn cast_rays_from(
        &mut self,
        (origin, r): ([f64; 3], [[f64; 3]; 3]),
        bearings: &[f64],
        max_range: f64,
    ) -> Vec<BeamTruth> {
        // Each beam's direction in the lidar's frame (cos, sin), and in the world's.
        let (mut known, mut local) = std::mem::take(&mut self.beams);
        if known != bearings {
            known.clear();
            known.extend_from_slice(bearings);
            local.clear();
            local.extend(bearings.iter().map(|b| {
                let (s, c) = (b + self.lidar_yaw).sin_cos();
                (c, s)
            }));
        }
        let dirs: Vec<[f64; 3]> = local
            .iter()
            .map(|&(c, s)| [0, 1, 2].map(|i| r[i][0] * c + r[i][1] * s))
            .collect();
        let (geoms, dists) = match &self.fan {
            Some(fan) => self.cast_fan(fan, origin, r, &local, &dirs, max_range),
            None => self.data.multi_ray(
                &origin,
                &dirs,
                Some(&self.ray_groups),
                true,
                None,
                max_range,
                None,
            ),
        };
        self.beams = (known, local);
        geoms
            .into_iter()
            .zip(dists)
            .map(|(geom, d)| match geom {
                Some(g) if d >= 0.0 && d <= max_range => BeamTruth {
                    distance: d,
                    geom: Some(g),
                },
                _ => BeamTruth {
                    distance: f64::INFINITY,
                    geom: None,
                },
            })
            .collect()
    }

    /// What `mj_multiRay` answers for a fan of rays in the lidar's scan plane (the nearest hit
    /// of each ray among the `fan` geoms, by MuJoCo's own `mju_rayGeom`, the lower geom id on
    /// a tie), with a cull that suits a fan: a geom is tried only on the rays that pass within
    /// its bounding sphere, a plane only on those steep enough to meet it within the cutoff,
    /// found with one dot product a ray, where `mj_multiRay` pays two `atan2` and a test of
    /// every body a ray. A hit is the same number either way; only which geoms are tried
    /// differs, and both culls keep every geom a ray can hit within the cutoff (the lidar tests
    /// check it against `mj_multiRay`, bit for bit).
    fn cast_fan(
        &self,
        fan: &[FanGeom],
        origin: [f64; 3],
        r: [[f64; 3]; 3],
        local: &[(f64, f64)],
        dirs: &[[f64; 3]],
        cutoff: f64,
    ) -> (Vec<Option<usize>>, Vec<f64>) {
        let (xpos, xmat) = (self.data.geom_xpos(), self.data.geom_xmat());
        let size = self.model().geom_size();
        let mut geom = vec![None; dirs.len()];
        let mut dist = vec![-1.0; dirs.len()];
        for g in fan {
            let p = xpos[g.id];
            let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let rb = g.rbound;
            if g.cut_off && d2.sqrt() > cutoff + rb {
                continue;
            }
            // A ray u is tried where a · u ≥ least, a being a vector in the lidar's frame:
            // a bounded geom's cone of rays that can meet its bounding sphere is
            // u · d ≥ √(|d|² − R²), d the centre from the origin; a plane, with its normal n and
            // the origin at height h over it, is met within the cutoff only by a ray with
            // u · n ≤ −h / cutoff. In the scan plane a · u = c·ax + s·ay, (ax, ay) being a in the
            // lidar's frame. Slacks of 1e-9 and 1e-6 keep rounding from dropping a grazing ray.
            let in_lidar = |v: [f64; 3]| {
                [
                    r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
                    r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
                ]
            };
            let cone = if g.kind != MjtGeomBase::mjGEOM_PLANE {
                (d2 > rb * rb).then(|| {
                    let [ax, ay] = in_lidar(d);
                    (ax, ay, (d2 - rb * rb).sqrt() - 1e-9 * d2.sqrt())
                })
            } else {
                let m = xmat[g.id];
                let n = [m[2], m[5], m[8]];
                let h = -(d[0] * n[0] + d[1] * n[1] + d[2] * n[2]);
                (h > 1e-9).then(|| {
                    let [ax, ay] = in_lidar(n.map(|v| -v));
                    (ax, ay, h / cutoff * (1.0 - 1e-6))
                })
            };
            if let Some((ax, ay, least)) = cone
                && (ax * ax + ay * ay).sqrt() < least
            {
                continue;
            }
            for (j, &(c, s)) in local.iter().enumerate() {
                if let Some((ax, ay, least)) = cone
                    && c * ax + s * ay < least
                {
                    continue;
                }
                let x = mujoco_rs::wrappers::fun::mju_ray_geom(
                    &p,
                    &xmat[g.id],
                    &size[g.id],
                    &origin,
                    &dirs[j],
                    g.kind,
                    None,
                );
                if x >= 0.0 && (x < dist[j] || dist[j] < 0.0) {
                    dist[j] = x;
                    geom[j] = Some(g.id);
                }
            }
        }
        (geom, dist)
    }

    /// The same rays cast by MuJoCo's `mj_multiRay` alone: the reference [`World::cast_rays`]
    /// is held to in the tests.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn cast_rays_by_mujoco(&mut self, bearings: &[f64], max_range: f64) -> Vec<BeamTruth> {
        let fan = self.fan.take();
        let hits = self.cast_rays(bearings, max_range);
        self.fan = fan;
        hits
    }

    /// Every geom's position and rotation (row-major) from the last kinematics pass.
    pub(super) fn geom_poses(&self) -> (&[[f64; 3]], &[[f64; 9]]) {
        (self.data.geom_xpos(), self.data.geom_xmat())
    }

    /// A geom's name, or `geom_ID` for an unnamed one (how summaries and labels name it).
    pub fn geom_label(&self, id: usize) -> String {
        self.geom_name(id)
            .map_or_else(|| format!("geom_{id}"), str::to_owned)
    }

    /// Name of a geom, if it has one.
    pub fn geom_name(&self, id: usize) -> Option<&str> {
        self.model().id_to_name(MjtObjBase::mjOBJ_GEOM, id)
    }

    /// World-frame (x, y) of a geom from the last kinematics pass: current for the world's
    /// static geoms (the marks), one step behind for the robot's.
    pub fn geom_position(&self, id: usize) -> [f64; 2] {
        let p = self.data.geom_xpos()[id];
        [p[0], p[1]]
    }

    /// The mocap body a geom moves with, if any (a walker: `<body mocap="true">`), as its
    /// mocap index.
    pub fn moving_geom(&self, g: usize) -> Option<usize> {
        let model = self.model();
        let body = model.geom_bodyid()[g];
        usize::try_from(model.body_mocapid()[body as usize]).ok()
    }

    /// The world's mocap bodies (walkers), by name, with their mocap index.
    pub fn walkers(&self) -> Vec<(String, usize)> {
        let model = self.model();
        (0..model.body_mocapid().len())
            .filter_map(|b| {
                let m = usize::try_from(model.body_mocapid()[b]).ok()?;
                let name = model.id_to_name(MjtObjBase::mjOBJ_BODY, b)?.to_owned();
                Some((name, m))
            })
            .collect()
    }

    /// The whole state's positions (MuJoCo's qpos: the world's free bodies', then the robot's
    /// base and wheels), for handing the state to another copy of the model.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// Every mocap body's (walker's) position, by mocap index.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn mocap_positions(&self) -> Vec<[f64; 3]> {
        self.data.mocap_pos().to_vec()
    }

    /// Walker `mocap`'s footprint radius (its geoms' largest extent from the body's vertical
    /// axis) and height (their highest point above the body's origin), m.
    pub fn walker_shape(&self, mocap: usize) -> (f64, f64) {
        let model = self.model();
        let (mut radius, mut height) = (0.0f64, 0.0f64);
        for g in 0..model.geom_type().len() {
            if self.moving_geom(g) != Some(mocap) {
                continue;
            }
            let [sx, sy, sz] = model.geom_size()[g];
            let pos = model.geom_pos()[g];
            let (r, half) = match model.geom_type()[g] {
                MjtGeomBase::mjGEOM_BOX => (sx.hypot(sy), sz),
                MjtGeomBase::mjGEOM_SPHERE => (sx, sx),
                MjtGeomBase::mjGEOM_CAPSULE => (sx, sy + sx),
                // Cylinders and anything else: radius and half-height as a cylinder's.
                _ => (sx, sy),
            };
            radius = radius.max(pos[0].hypot(pos[1]) + r);
            height = height.max(pos[2] + half);
        }
        (radius, height)
    }

    /// Moves walker `mocap` to (x, y), at its height.
    pub fn set_walker(&mut self, mocap: usize, [x, y]: [f64; 2]) {
        let p = &mut self.data.mocap_pos_mut()[mocap];
        p[0] = x;
        p[1] = y;
    }

    /// Every cylinder of the world (the poles, i.e. the true marks), by name, with its (x, y);
    /// not the walkers'.
    pub fn poles(&self) -> Vec<(String, [f64; 2])> {
        let model = self.model();
        (0..model.geom_type().len())
            .filter(|&g| {
                model.geom_type()[g] == MjtGeomBase::mjGEOM_CYLINDER
                    && !self.is_robot_geom(g)
                    && self.moving_geom(g).is_none()
            })
            .map(|g| {
                let name = self.geom_label(g);
                (name, self.geom_position(g))
            })
            .collect()
    }

    /// The side faces of every box of the world (walls, pillars): the true map of line
    /// features, each with the geom it belongs to.
    pub fn wall_faces(&self) -> Vec<(usize, TrueFace)> {
        let model = self.model();
        let mut out = Vec::new();
        // A box whose top is below the scan plane (a floor patch, a kerb) is no wall the lidar
        // sees (boxes upright: their z half-size is their half-height).
        let scan_z = self.lidar_frame().0[2];
        for g in 0..model.geom_type().len() {
            if model.geom_type()[g] != MjtGeomBase::mjGEOM_BOX
                || self.is_robot_geom(g)
                || self.moving_geom(g).is_some()
            {
                continue;
            }
            let pos = self.data.geom_xpos()[g];
            let m = self.data.geom_xmat()[g];
            let size = model.geom_size()[g];
            if pos[2] + size[2] < scan_z {
                continue;
            }
            // Local x and y axes in the world (columns of the row-major rotation).
            let ax = [m[0], m[3]];
            let ay = [m[1], m[4]];
            let name = self.geom_label(g);
            for (axis, other, half, half_other, tag) in [
                (ax, ay, size[0], size[1], "x"),
                (ay, ax, size[1], size[0], "y"),
            ] {
                for sign in [1.0, -1.0] {
                    let n = [sign * axis[0], sign * axis[1]];
                    let q = [pos[0] + half * n[0], pos[1] + half * n[1]];
                    out.push((
                        g,
                        TrueFace {
                            name: format!("{name}.{}{tag}", if sign > 0.0 { '+' } else { '-' }),
                            start: [q[0] - half_other * other[0], q[1] - half_other * other[1]],
                            end: [q[0] + half_other * other[0], q[1] + half_other * other[1]],
                            normal: n,
                        },
                    ));
                }
            }
        }
        out
    }

    /// True if the geom belongs to the robot.
    pub fn is_robot_geom(&self, id: usize) -> bool {
        self.model().geom_group()[id] as usize == ROBOT_GEOM_GROUP
    }
}

pub(super) fn quat_to_mat([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}
