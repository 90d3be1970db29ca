//! The serial chain from a base link to a tip link: forward kinematics and Jacobians.

use nalgebra::{
    Isometry3, Matrix6xX, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3,
};

use multiversion::multiversion;
use multiversion::target::match_target;

use crate::error::{JointsError, ModelError};
use crate::robot::{Geometry, JointKind, JointLimits, RobotModel};
use crate::trig::{half_sin_cos, LANES};

/// How an actuated joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Rotation about the axis (revolute or continuous joint).
    Rotation,
    /// Translation along the axis (prismatic joint).
    Translation,
}

/// One actuated joint of a chain.
#[derive(Debug, Clone)]
pub struct ChainJoint {
    pub name: String,
    pub kind: JointKind,
    pub motion: Motion,
    /// Unit axis in the joint's own frame.
    pub axis: Unit<Vector3<f64>>,
    /// Pose of this joint's frame (at zero position) in the previous joint's frame (or in the
    /// base link frame for the first joint), fixed joints in between folded in.
    pub origin: Isometry3<f64>,
    pub limits: JointLimits,
    /// `origin.rotation * (0, axis)` as a quaternion: a revolute joint's rotated frame is
    /// `cos(q/2) origin.rotation + sin(q/2) axis_quat`, which saves a quaternion product.
    axis_quat: Quaternion<f64>,
    /// Whether `origin` has a translation (FK skips rotating a zero vector).
    shifts: bool,
    /// Whether `axis` is the unit z axis (the URDF default, and every joint of the shipped
    /// arms): its world direction is then a column of the frame's rotation.
    axis_is_z: bool,
}

/// The motion of a joint off the chain (a gripper finger's) that a link hangs from: the chain
/// does not drive it, so the link may be anywhere in the joint's range.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    pub name: String,
    pub motion: Motion,
    /// Pose of the joint's frame (at zero position, every off-chain joint at zero) in the frame
    /// the link moves with ([`ChainLink::frame`]).
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint's own frame.
    pub axis: Unit<Vector3<f64>>,
    /// The joint's range (radians or metres): its position limits, one turn for a continuous
    /// joint.
    pub lower: f64,
    pub upper: f64,
}

/// A link of the chain's rigid-body model: a link of the base-to-tip path, a link attached to
/// one of them through fixed joints (hand, flange, tool frames), or a link that hangs from the
/// end effector through joints off the chain (gripper fingers), with those joints' motions.
#[derive(Debug, Clone)]
pub struct ChainLink {
    pub name: String,
    /// Which frame the link moves with: 0 is the base link, `i + 1` the frame after actuated joint `i`.
    pub frame: usize,
    /// Pose of the link in that frame (off-chain joints at zero).
    pub offset: Isometry3<f64>,
    /// The off-chain joints between the link and its frame, the link's own parent joint first:
    /// the link is anywhere they can move it (empty for a link rigid in its frame).
    pub sweeps: Vec<Sweep>,
    /// Which shortcut FK may take for `offset`.
    offset_kind: OffsetKind,
    /// The link's world pose when it moves with the base (frame 0): fixed by the base pose.
    fixed_pose: Isometry3<f64>,
    pub collision: Vec<Geometry>,
    pub visual: Vec<Geometry>,
}

/// The shape of a fixed offset, so that FK skips the work an identity or a pure rotation needs
/// none of (most link offsets in real URDFs are one or the other).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OffsetKind {
    Identity,
    Rotation,
    General,
    /// A link of frame 0: its world pose does not depend on the joints.
    Fixed,
}

impl OffsetKind {
    fn of(offset: &Isometry3<f64>) -> Self {
        if offset.translation.vector != Vector3::zeros() {
            OffsetKind::General
        } else if offset.rotation == UnitQuaternion::identity() {
            OffsetKind::Identity
        } else {
            OffsetKind::Rotation
        }
    }
}

/// A serial kinematic chain from a named base link to a named tip link, with a fixed tool centre
/// point (TCP) offset from the tip and a pose of the base in the world.
///
/// Joint configurations are slices with one value per actuated joint, base to tip, in radians
/// (metres for prismatic joints). Poses are in the world frame unless a name says otherwise.
#[derive(Debug, Clone)]
pub struct Chain {
    base: String,
    tip: String,
    joints: Vec<ChainJoint>,
    links: Vec<ChainLink>,
    tip_link: usize,
    tcp: Isometry3<f64>,
    base_pose: Isometry3<f64>,
    /// The first joint with the base pose folded into its origin: FK starts from it, one
    /// composition fewer.
    first_in_world: Option<ChainJoint>,
    /// Which shortcut FK may take for `tcp_in_frame`.
    tcp_kind: OffsetKind,
    /// `links[tip_link].offset * tcp`, applied to the tip's frame.
    pub(crate) tcp_in_frame: Isometry3<f64>,
    /// Whether the TCP offset is the identity: the TCP's pose is then the tip link's.
    tcp_is_tip: bool,
}

/// Every frame of a chain at one configuration, in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    /// `joints[0]` is the base link; `joints[i + 1]` the frame of actuated joint `i` after its motion.
    pub joints: Vec<Isometry3<f64>>,
    /// One pose per [`ChainLink`], in [`Chain::links`] order.
    pub links: Vec<Isometry3<f64>>,
    /// The TCP.
    pub tcp: Isometry3<f64>,
}

impl RobotModel {
    /// The serial chain from link `base` down to link `tip` with an identity TCP and base pose.
    ///
    /// Errors: unknown base or tip, no chain between them, unsupported or mimic joints on the
    /// path (floating, planar, spherical; limits were checked when the URDF was read).
    pub fn chain(&self, base: &str, tip: &str) -> Result<Chain, ModelError> {
        let base_i = self
            .link_index(base)
            .ok_or_else(|| ModelError::UnknownBase {
                link: base.to_string(),
                available: self.links.len(),
            })?;
        let tip_i = self.link_index(tip).ok_or_else(|| ModelError::UnknownTip {
            link: tip.to_string(),
            available: self.links.len(),
        })?;
        let path = self
            .path(base_i, tip_i)
            .ok_or_else(|| ModelError::NoChain {
                base: base.to_string(),
                tip: tip.to_string(),
            })?;

        // Walk the path, folding fixed joints into the next actuated joint's origin.
        let mut joints = Vec::new();
        // Frame and offset of every link met so far, by link index.
        let mut placed: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; self.links.len()];
        placed[base_i] = Some((0, Isometry3::identity()));
        let mut pending = Isometry3::identity(); // pose of the current path link in the current frame
        for &j in &path {
            let joint = &self.joints[j];
            if let Some(m) = &joint.mimic {
                return Err(ModelError::MimicJoint {
                    joint: joint.name.clone(),
                    mimics: m.clone(),
                });
            }
            let child = self.link_index(&joint.child).expect("validated tree");
            match joint.kind {
                JointKind::Fixed => {
                    pending *= joint.origin;
                    placed[child] = Some((joints.len(), pending));
                }
                JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => {
                    let origin = pending * joint.origin;
                    let motion = if joint.kind == JointKind::Prismatic {
                        Motion::Translation
                    } else {
                        Motion::Rotation
                    };
                    joints.push(ChainJoint::new(
                        joint.name.clone(),
                        joint.kind,
                        motion,
                        joint.axis,
                        origin,
                        joint.limits,
                    ));
                    pending = Isometry3::identity();
                    placed[child] = Some((joints.len(), pending));
                }
                JointKind::Unsupported(kind) => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind,
                    });
                }
            }
        }

        // Links attached to the path through fixed joints, in either direction, and links that
        // hang below the end effector (the links that move with the last joint's frame)
        // through joints off the path: gripper fingers (revolute, continuous, prismatic, mimic
        // ones included), placed with those joints at zero and their ranges recorded. Joints
        // off the path elsewhere (a head, wheels, another arm) are not followed: their links
        // are not part of the chain's model.
        let last = joints.len();
        let mut sweeps: Vec<Vec<Sweep>> = vec![Vec::new(); self.links.len()];
        let mut changed = true;
        while changed {
            changed = false;
            for joint in &self.joints {
                let p = self.link_index(&joint.parent).expect("validated tree");
                let c = self.link_index(&joint.child).expect("validated tree");
                match (joint.kind, placed[p], placed[c]) {
                    (JointKind::Fixed, Some((f, off)), None) => {
                        placed[c] = Some((f, off * joint.origin));
                        sweeps[c] = sweeps[p].clone();
                        changed = true;
                    }
                    (JointKind::Fixed, None, Some((f, off))) => {
                        placed[p] = Some((f, off * joint.origin.inverse()));
                        sweeps[p] = sweeps[c].clone();
                        changed = true;
                    }
                    (
                        JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic,
                        Some((f, off)),
                        None,
                    ) if f == last => {
                        let origin = off * joint.origin;
                        let (lower, upper) = if joint.kind == JointKind::Continuous {
                            (-std::f64::consts::PI, std::f64::consts::PI)
                        } else {
                            (joint.limits.lower, joint.limits.upper)
                        };
                        let motion = if joint.kind == JointKind::Prismatic {
                            Motion::Translation
                        } else {
                            Motion::Rotation
                        };
                        let mut s = vec![Sweep {
                            name: joint.name.clone(),
                            motion,
                            origin,
                            axis: joint.axis,
                            lower,
                            upper,
                        }];
                        s.extend(sweeps[p].iter().cloned());
                        placed[c] = Some((f, origin));
                        sweeps[c] = s;
                        changed = true;
                    }
                    _ => {}
                }
            }
        }

        let mut links = Vec::new();
        let mut tip_link = 0;
        for (i, slot) in placed.iter().enumerate() {
            if let Some((frame, offset)) = *slot {
                if i == tip_i {
                    tip_link = links.len();
                }
                let l = &self.links[i];
                links.push(ChainLink {
                    name: l.name.clone(),
                    frame,
                    offset,
                    offset_kind: if frame == 0 {
                        OffsetKind::Fixed
                    } else {
                        OffsetKind::of(&offset)
                    },
                    fixed_pose: offset,
                    sweeps: sweeps[i].clone(),
                    collision: l.collision.clone(),
                    visual: l.visual.clone(),
                });
            }
        }
        let tcp_in_frame = links[tip_link].offset;
        Ok(Chain {
            base: base.to_string(),
            tip: tip.to_string(),
            joints,
            links,
            tip_link,
            tcp: Isometry3::identity(),
            base_pose: Isometry3::identity(),
            first_in_world: None,
            tcp_kind: OffsetKind::of(&tcp_in_frame),
            tcp_is_tip: true,
            tcp_in_frame,
        }
        .with_base_pose(Isometry3::identity()))
    }
}

impl Chain {
    /// Sets the fixed TCP offset, a pose in the tip link's frame.
    pub fn with_tcp(mut self, tcp: Isometry3<f64>) -> Self {
        self.tcp = tcp;
        self.tcp_in_frame = self.links[self.tip_link].offset * tcp;
        self.tcp_kind = OffsetKind::of(&self.tcp_in_frame);
        self.tcp_is_tip = tcp == Isometry3::identity();
        self
    }

    /// Sets the pose of the base link in the world.
    pub fn with_base_pose(mut self, base_pose: Isometry3<f64>) -> Self {
        self.base_pose = base_pose;
        self.first_in_world = self.joints.first().map(|j| {
            ChainJoint::new(
                j.name.clone(),
                j.kind,
                j.motion,
                j.axis,
                base_pose * j.origin,
                j.limits,
            )
        });
        for link in self.links.iter_mut().filter(|l| l.frame == 0) {
            link.fixed_pose = base_pose * link.offset;
        }
        self
    }

    pub fn base(&self) -> &str {
        &self.base
    }
    pub fn tip(&self) -> &str {
        &self.tip
    }
    pub fn tcp(&self) -> &Isometry3<f64> {
        &self.tcp
    }
    pub fn base_pose(&self) -> &Isometry3<f64> {
        &self.base_pose
    }
    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
    /// The actuated joints, base to tip.
    pub fn joints(&self) -> &[ChainJoint] {
        &self.joints
    }
    /// The links of the rigid-body model.
    pub fn links(&self) -> &[ChainLink] {
        &self.links
    }
    /// Index of the link named `name` in [`Chain::links`].
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }
    /// Names of the actuated joints, base to tip.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// Checks that `q` has one finite value per joint within the joint's limits.
    pub fn validate_joints(&self, q: &[f64]) -> Result<(), JointsError> {
        self.validate_finite(q)?;
        for (i, (j, &v)) in self.joints.iter().zip(q).enumerate() {
            if !j.limits.contains(v) {
                return Err(JointsError::OutOfLimits {
                    index: i,
                    joint: j.name.clone(),
                    position: v,
                    min: j.limits.lower,
                    max: j.limits.upper,
                });
            }
        }
        Ok(())
    }

    /// Checks that `q` has one finite value per joint (limits not checked).
    pub fn validate_finite(&self, q: &[f64]) -> Result<(), JointsError> {
        if q.len() != self.dof() {
            return Err(JointsError::WrongJointCount {
                expected: self.dof(),
                got: q.len(),
            });
        }
        if let Some((i, &v)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(JointsError::NotFinite {
                index: i,
                joint: self.joints[i].name.clone(),
                value: v,
            });
        }
        Ok(())
    }

    /// An empty [`Frames`] sized for this chain, to be filled by [`Chain::frames_into`].
    pub fn new_frames(&self) -> Frames {
        Frames {
            joints: vec![Isometry3::identity(); self.dof() + 1],
            links: vec![Isometry3::identity(); self.links.len()],
            tcp: Isometry3::identity(),
        }
    }

    /// Forward kinematics of every frame, link and the TCP at `q`.
    ///
    /// # Panics
    /// When `q.len() != self.dof()`; use [`Chain::validate_joints`] on untrusted input.
    pub fn frames(&self, q: &[f64]) -> Frames {
        let mut f = self.new_frames();
        self.frames_into(q, &mut f);
        f
    }

    /// [`Chain::frames`] into a reused buffer (no allocation).
    pub fn frames_into(&self, q: &[f64], out: &mut Frames) {
        self.joint_frames_into(q, &mut out.joints);
        for (pose, link) in out.links.iter_mut().zip(&self.links) {
            let frame = &out.joints[link.frame];
            *pose = match link.offset_kind {
                OffsetKind::Identity => *frame,
                OffsetKind::Rotation => {
                    Isometry3::from_parts(frame.translation, frame.rotation * link.offset.rotation)
                }
                OffsetKind::General => frame * link.offset,
                OffsetKind::Fixed => link.fixed_pose,
            };
        }
        if self.tcp_is_tip {
            out.tcp = out.links[self.tip_link];
            return;
        }
        let tip_frame = self.links[self.tip_link].frame;
        let tip = &out.joints[tip_frame];
        out.tcp = match self.tcp_kind {
            OffsetKind::Identity => *tip,
            OffsetKind::Rotation => {
                Isometry3::from_parts(tip.translation, tip.rotation * self.tcp_in_frame.rotation)
            }
            OffsetKind::Fixed | OffsetKind::General => tip * self.tcp_in_frame,
        };
    }

    /// The frames of the base and of each actuated joint after its motion (`dof + 1` poses).
    pub fn joint_frames_into(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        assert_eq!(
            q.len(),
            self.dof(),
            "joint configuration has the wrong length"
        );
        assert_eq!(
            out.len(),
            self.dof() + 1,
            "frame buffer has the wrong length"
        );
        joint_frames_dispatched(self, q, out);
    }

    /// [`Self::joint_frames_into`] after the checks; `FUSED`: see [`crate::trig`].
    #[inline(always)]
    fn joint_frames_with<const FUSED: bool>(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        out[0] = self.base_pose;
        let Some(first) = &self.first_in_world else {
            return;
        };
        let (mut s, mut c) = ([0.0; LANES], [0.0; LANES]);
        for (chunk, qs) in q.chunks(LANES).enumerate() {
            half_sin_cos::<FUSED>(qs, &mut s, &mut c);
            for (k, &qi) in qs.iter().enumerate() {
                let i = chunk * LANES + k;
                out[i + 1] = if i == 0 {
                    first.local_pose_with(qi, s[k], c[k])
                } else {
                    self.joints[i].pose_after(&out[i], qi, s[k], c[k])
                };
            }
        }
    }

    /// The TCP pose at `q` (world frame).
    pub fn tcp_pose(&self, q: &[f64]) -> Isometry3<f64> {
        assert_eq!(
            q.len(),
            self.dof(),
            "joint configuration has the wrong length"
        );
        tcp_pose_dispatched(self, q)
    }

    /// [`Self::tcp_pose`] after the check; `FUSED`: see [`crate::trig`].
    #[inline(always)]
    fn tcp_pose_with<const FUSED: bool>(&self, q: &[f64]) -> Isometry3<f64> {
        let Some(first) = &self.first_in_world else {
            return self.base_pose * self.tcp_in_frame;
        };
        let (mut s, mut c) = ([0.0; LANES], [0.0; LANES]);
        let mut t = self.base_pose;
        for (chunk, qs) in q.chunks(LANES).enumerate() {
            half_sin_cos::<FUSED>(qs, &mut s, &mut c);
            for (k, &qi) in qs.iter().enumerate() {
                let i = chunk * LANES + k;
                t = if i == 0 {
                    first.local_pose_with(qi, s[k], c[k])
                } else {
                    self.joints[i].pose_after(&t, qi, s[k], c[k])
                };
            }
        }
        t * self.tcp_in_frame
    }

    /// The geometric Jacobian (6 x dof) of the TCP at `q`: rows 0-2 map joint velocities to the
    /// TCP's linear velocity, rows 3-5 to its angular velocity, both in the world frame.
    pub fn tcp_jacobian(&self, q: &[f64]) -> Matrix6xX<f64> {
        // Frames on the stack for arms of up to 8 joints (all of them in practice).
        let mut stack = [Isometry3::identity(); 9];
        let mut heap = Vec::new();
        let frames: &mut [Isometry3<f64>] = if self.dof() < stack.len() {
            &mut stack[..self.dof() + 1]
        } else {
            heap.resize(self.dof() + 1, Isometry3::identity());
            &mut heap
        };
        self.joint_frames_into(q, frames);
        let tcp = frames[self.dof()] * self.tcp_in_frame;
        let point = tcp.translation.vector;
        // Columns written once into a plain allocation (a zeroed matrix cost a calloc, and
        // zeroing element by element, more than the columns themselves).
        let mut data = Vec::with_capacity(6 * self.dof());
        for (j, f) in self.joints.iter().zip(&frames[1..]) {
            data.extend_from_slice(&j.jacobian_column(f, &point));
        }
        Matrix6xX::from_vec(data)
    }

    /// The geometric Jacobian (6 x dof) of a point fixed to link `link` (index into
    /// [`Chain::links`]), given the joint frames from [`Chain::joint_frames_into`] and the point's
    /// current world position. Columns of joints that do not move the link are zero.
    pub fn link_point_jacobian(
        &self,
        frames: &[Isometry3<f64>],
        link: usize,
        point: &Point3<f64>,
    ) -> Matrix6xX<f64> {
        let mut jac = Matrix6xX::zeros(self.dof());
        self.point_jacobian_into(frames, self.links[link].frame, point, &mut jac);
        jac
    }

    /// The Jacobian of a world point moving with frame `frame` (0 = base, i + 1 = after joint i),
    /// written into `jac` (6 x dof).
    pub fn point_jacobian_into(
        &self,
        frames: &[Isometry3<f64>],
        frame: usize,
        point: &Point3<f64>,
        jac: &mut Matrix6xX<f64>,
    ) {
        for (i, j) in self.joints.iter().enumerate() {
            let column = if i < frame {
                j.jacobian_column(&frames[i + 1], &point.coords)
            } else {
                [0.0; 6]
            };
            jac.column_mut(i).copy_from_slice(&column);
        }
    }
}

/// [`Chain::joint_frames_into`] compiled twice: for the baseline target and for x86-64 with
/// AVX2 and FMA (where the half angles' sines and cosines are one vectorised polynomial pass,
/// see [`crate::trig`]); the build is picked at run time on the first call.
#[multiversion(targets("x86_64+avx2+fma"))]
fn joint_frames_dispatched(chain: &Chain, q: &[f64], out: &mut [Isometry3<f64>]) {
    match_target! {
        "x86_64+avx2+fma" => chain.joint_frames_with::<true>(q, out),
        _ => chain.joint_frames_with::<false>(q, out),
    }
}

/// [`Chain::tcp_pose`], dispatched as [`joint_frames_dispatched`].
#[multiversion(targets("x86_64+avx2+fma"))]
fn tcp_pose_dispatched(chain: &Chain, q: &[f64]) -> Isometry3<f64> {
    match_target! {
        "x86_64+avx2+fma" => chain.tcp_pose_with::<true>(q),
        _ => chain.tcp_pose_with::<false>(q),
    }
}

impl ChainJoint {
    /// This joint's column of the geometric Jacobian of a world point, given the joint's frame
    /// `f` after its motion: (linear velocity; angular velocity) per unit joint velocity.
    #[inline]
    fn jacobian_column(&self, f: &Isometry3<f64>, point: &Vector3<f64>) -> [f64; 6] {
        let axis = if self.axis_is_z {
            // The rotation's third column.
            let (w, x, y, z) = (f.rotation.w, f.rotation.i, f.rotation.j, f.rotation.k);
            Vector3::new(
                2.0 * (x * z + w * y),
                2.0 * (y * z - w * x),
                1.0 - 2.0 * (x * x + y * y),
            )
        } else {
            f.rotation * self.axis.into_inner()
        };
        match self.motion {
            Motion::Rotation => {
                let lin = axis.cross(&(point - f.translation.vector));
                [lin.x, lin.y, lin.z, axis.x, axis.y, axis.z]
            }
            Motion::Translation => [axis.x, axis.y, axis.z, 0.0, 0.0, 0.0],
        }
    }

    fn new(
        name: String,
        kind: JointKind,
        motion: Motion,
        axis: Unit<Vector3<f64>>,
        origin: Isometry3<f64>,
        limits: JointLimits,
    ) -> Self {
        ChainJoint {
            name,
            kind,
            motion,
            axis,
            origin,
            limits,
            axis_quat: origin.rotation.into_inner() * Quaternion::from_imag(axis.into_inner()),
            shifts: origin.translation.vector != Vector3::zeros(),
            axis_is_z: axis.into_inner() == Vector3::z(),
        }
    }

    /// `parent * self.local_pose(q)`, without rotating a zero origin translation; `(s, c)` are
    /// `sin(q/2)`, `cos(q/2)` (unused by a prismatic joint).
    #[inline(always)]
    fn pose_after(&self, parent: &Isometry3<f64>, q: f64, s: f64, c: f64) -> Isometry3<f64> {
        if self.motion == Motion::Rotation && !self.shifts {
            let rot = self.origin.rotation.into_inner() * c + self.axis_quat * s;
            Isometry3::from_parts(
                parent.translation,
                parent.rotation * UnitQuaternion::new_unchecked(rot),
            )
        } else {
            parent * self.local_pose_with(q, s, c)
        }
    }

    /// Pose of this joint's frame after motion `q`, in the previous frame.
    #[inline]
    pub fn local_pose(&self, q: f64) -> Isometry3<f64> {
        let (s, c) = match self.motion {
            Motion::Rotation => (0.5 * q).sin_cos(),
            Motion::Translation => (0.0, 1.0),
        };
        self.local_pose_with(q, s, c)
    }

    /// [`Self::local_pose`] given `(s, c) = (sin(q/2), cos(q/2))` for a revolute joint.
    #[inline(always)]
    fn local_pose_with(&self, q: f64, s: f64, c: f64) -> Isometry3<f64> {
        match self.motion {
            Motion::Rotation => {
                let rot = self.origin.rotation.into_inner() * c + self.axis_quat * s;
                Isometry3::from_parts(self.origin.translation, UnitQuaternion::new_unchecked(rot))
            }
            Motion::Translation => {
                let t = self.origin.translation.vector
                    + self.origin.rotation * (self.axis.into_inner() * q);
                Isometry3::from_parts(Translation3::from(t), self.origin.rotation)
            }
        }
    }
}
