//! The simulated tasks: which objects a scene holds and where, where they must go, and whether
//! the task is done, judged from the simulation's own object poses (the arm state's
//! `objects`), never from what an operator believes. Three processes read this: arm-bridge
//! builds the scene from it, the scripted operator plans from it, the supervisor scores it.
//!
//! Positions are in arm 0's base frame (x forward, y left, z up), metres; the table top is at
//! [`TABLE_TOP_Z_M`].

use serde::{Deserialize, Serialize};
use shared_types::arm::ObjectPose;

/// The table top in arm 0's base frame, metres (gym-xarm's table, the arm on its edge).
pub const TABLE_TOP_Z_M: f64 = -0.1125;

/// A simulated task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// One cube lifted off the table (the original scripted demo; open-loop script).
    Lift,
    /// Three objects of different shapes, each carried at least 0.6 m to its target zone.
    #[default]
    PickAndPlace,
    /// A peg grasped and inserted 2 cm deep into a hole with 2 mm clearance.
    PegInHole,
    /// Two arms, one per hand, carry a large container by its two handles from one table to
    /// a higher one beyond a gap (the paper's dual-arm task).
    DualArm,
    /// A drawer pulled open by its handle, a cube put in it, the drawer pushed shut (the
    /// paper's object storage in a drawer).
    Drawer,
}

/// A graspable object's shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box of these half sizes, metres.
    Box {
        /// Half sizes x, y, z.
        half_m: [f64; 3],
    },
    /// An upright cylinder.
    Cylinder {
        /// Radius, metres.
        radius_m: f64,
        /// Half height, metres.
        half_height_m: f64,
    },
}

impl Shape {
    /// Half of the object's height, metres.
    pub fn half_height_m(&self) -> f64 {
        match *self {
            Shape::Box { half_m } => half_m[2],
            Shape::Cylinder { half_height_m, .. } => half_height_m,
        }
    }
}

/// One free object of a task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskObject {
    /// Its name in the scene (its free joint is `<name>_joint`).
    pub name: &'static str,
    /// Its shape.
    pub shape: Shape,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Colour, RGBA.
    pub rgba: [f32; 4],
    /// Where it starts, resting on the table: its centre's x, y (z follows from the shape).
    pub start_xy_m: [f64; 2],
    /// Where it must end (pick-and-place: the centre of its target zone), x, y.
    pub target_xy_m: [f64; 2],
    /// The top of the surface it must end on, base frame z (the table, or the dual-arm
    /// task's second table).
    pub target_surface_z_m: f64,
}

impl TaskObject {
    /// Its centre at the start, resting on the table.
    pub fn start_m(&self) -> [f64; 3] {
        [
            self.start_xy_m[0],
            self.start_xy_m[1],
            TABLE_TOP_Z_M + self.shape.half_height_m(),
        ]
    }

    /// Its centre resting on its target surface at its target.
    pub fn target_m(&self) -> [f64; 3] {
        [
            self.target_xy_m[0],
            self.target_xy_m[1],
            self.target_surface_z_m + self.shape.half_height_m(),
        ]
    }

    /// The end effector holds it this far above its centre, metres: the finger pads straddle
    /// a point 1 cm above the end-effector point, at most 2.5 cm below the object's top and
    /// at least 1.5 cm above the table.
    pub fn grasp_offset_m(&self) -> f64 {
        let half = self.shape.half_height_m();
        (half - 0.035).max(-0.01).max(-(half - 0.015))
    }

    /// The height its centre travels at when carried: its bottom [`CARRY_CLEARANCE_M`] above
    /// the table, clear of every object standing on it.
    pub fn carry_z_m(&self) -> f64 {
        TABLE_TOP_Z_M + CARRY_CLEARANCE_M + self.shape.half_height_m()
    }

    /// How far it must be carried, metres.
    pub fn carry_m(&self) -> f64 {
        let [a, b] = self.start_xy_m;
        let [c, d] = self.target_xy_m;
        ((c - a).powi(2) + (d - b).powi(2)).sqrt()
    }
}

/// How high above the table a carried object's bottom travels, metres: above the tallest
/// object (8 cm) and the hole's block, with room for the fingers.
pub const CARRY_CLEARANCE_M: f64 = 0.11;

/// Half size of a pick-and-place target zone (a square on the table), metres.
pub const ZONE_HALF_M: f64 = 0.05;

/// An object counts as placed when resting: its centre at most this far above where it would
/// rest on the table, metres.
pub const RESTING_TOLERANCE_M: f64 = 0.015;

/// The hole of the peg-in-hole task: a square socket in a block fixed to the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hole {
    /// Centre of the socket, x, y.
    pub center_xy_m: [f64; 2],
    /// Half width of the square socket, metres (the peg's radius plus half the clearance).
    pub inner_half_m: f64,
    /// Half width of the block, metres.
    pub outer_half_m: f64,
    /// Height of the block above the table, metres.
    pub height_m: f64,
    /// Depth of the socket from the block's top, metres.
    pub depth_m: f64,
}

impl Hole {
    /// The block's top, base frame z.
    pub fn top_z_m(&self) -> f64 {
        TABLE_TOP_Z_M + self.height_m
    }
}

/// The peg-in-hole task's hole.
pub const HOLE: Hole = Hole {
    center_xy_m: [0.38, 0.10],
    inner_half_m: PEG_RADIUS_M + 0.001,
    outer_half_m: 0.045,
    height_m: 0.035,
    depth_m: 0.030,
};

/// The peg's radius, metres (a 20 mm peg in a 22 mm socket: 2 mm clearance).
pub const PEG_RADIUS_M: f64 = 0.010;

/// How deep the peg must be in the hole for the task to count as done, metres.
pub const INSERTION_DEPTH_M: f64 = 0.020;

/// How deep a peg with its centre at `pos_m` reaches below the block's top, metres (negative:
/// above it).
fn insertion_m(peg: &TaskObject, pos_m: [f64; 3]) -> f64 {
    HOLE.top_z_m() - (pos_m[2] - peg.shape.half_height_m())
}

/// The lift demo's one cube: 5 cm, on the table in front of the arm, gym-xarm's block colour
/// (its `block_mat`). It has no target: the demo only shows it moved.
const LIFT: [TaskObject; 1] = [TaskObject {
    name: "cube",
    shape: Shape::Box {
        half_m: [0.025, 0.025, 0.025],
    },
    mass_kg: 0.05,
    rgba: [0.373, 0.678, 0.627, 1.0],
    start_xy_m: [0.315, 0.02],
    target_xy_m: [0.315, 0.02],
    target_surface_z_m: TABLE_TOP_Z_M,
}];

const PICK_AND_PLACE: [TaskObject; 3] = [
    TaskObject {
        name: "cube",
        shape: Shape::Box {
            half_m: [0.025, 0.025, 0.025],
        },
        mass_kg: 0.05,
        rgba: [0.85, 0.25, 0.2, 1.0],
        start_xy_m: [0.30, -0.31],
        target_xy_m: [0.30, 0.31],
        target_surface_z_m: TABLE_TOP_Z_M,
    },
    TaskObject {
        name: "cylinder",
        shape: Shape::Cylinder {
            radius_m: 0.022,
            half_height_m: 0.03,
        },
        mass_kg: 0.05,
        rgba: [0.2, 0.55, 0.85, 1.0],
        start_xy_m: [0.40, -0.31],
        target_xy_m: [0.40, 0.31],
        target_surface_z_m: TABLE_TOP_Z_M,
    },
    TaskObject {
        name: "bar",
        shape: Shape::Box {
            half_m: [0.018, 0.018, 0.04],
        },
        mass_kg: 0.05,
        rgba: [0.3, 0.75, 0.3, 1.0],
        start_xy_m: [0.48, -0.30],
        target_xy_m: [0.48, 0.30],
        target_surface_z_m: TABLE_TOP_Z_M,
    },
];

const PEG: [TaskObject; 1] = [TaskObject {
    name: "peg",
    shape: Shape::Cylinder {
        radius_m: PEG_RADIUS_M,
        half_height_m: 0.04,
    },
    mass_kg: 0.03,
    rgba: [0.9, 0.7, 0.2, 1.0],
    start_xy_m: [0.32, -0.14],
    target_xy_m: HOLE.center_xy_m,
    target_surface_z_m: TABLE_TOP_Z_M,
}];

/// The drawer task's cabinet and drawer: a box on the table open towards the arm, a tray in
/// it on a slide (a prismatic joint with damping and dry friction), an upright handle on a
/// bracket in front of the tray. Base frame: the drawer opens towards the arm (-x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drawer {
    /// The cabinet's open front, x.
    pub front_x_m: f64,
    /// The cabinet's depth (x), metres.
    pub depth_m: f64,
    /// The cabinet's and the drawer's middle, y.
    pub center_y_m: f64,
    /// Half the tray's inside width (y), metres.
    pub inner_half_width_m: f64,
    /// The tray's inside length (x), metres.
    pub inner_length_m: f64,
    /// The tray's walls above its floor's top, metres.
    pub wall_height_m: f64,
    /// The tray's floor top above the table, metres.
    pub floor_m: f64,
    /// The underside of the cabinet's top panel above the table, metres.
    pub panel_m: f64,
    /// How far the slide lets it out, metres.
    pub travel_m: f64,
    /// Its slide's damping (N s/m) and dry friction (N).
    pub damping: f64,
    /// Dry friction of the slide, N.
    pub friction_n: f64,
    /// The handle's centre in front of the tray's front wall (x), metres.
    pub handle_ahead_m: f64,
    /// The handle's radius, metres.
    pub handle_radius_m: f64,
    /// Half its height; it stands on the front wall's top.
    pub handle_half_height_m: f64,
    /// Open: pulled out at least this far (the cube fits through), metres.
    pub open_m: f64,
    /// Shut: out at most this far, metres.
    pub shut_within_m: f64,
}

impl Drawer {
    /// The handle's centre with the drawer shut, base frame.
    pub fn handle_shut_m(&self) -> [f64; 3] {
        [
            self.front_x_m - self.handle_ahead_m,
            self.center_y_m,
            TABLE_TOP_Z_M + self.floor_m + self.wall_height_m + self.handle_half_height_m,
        ]
    }

    /// How far the drawer is out, from its handle's position (base frame), metres.
    pub fn out_m(&self, handle: [f64; 3]) -> f64 {
        self.handle_shut_m()[0] - handle[0]
    }

    /// Where the cube goes when the drawer is out by `out_m`: the middle of the tray's part
    /// outside the cabinet, resting on its floor.
    pub fn cube_target_m(&self, out_m: f64, cube_half_m: f64) -> [f64; 3] {
        let inner_front = self.front_x_m - out_m;
        [
            (inner_front + self.front_x_m) / 2.0,
            self.center_y_m,
            TABLE_TOP_Z_M + self.floor_m + cube_half_m,
        ]
    }

    /// Whether a point (base frame) is inside the tray of a drawer out by `out_m`, below its
    /// walls' top.
    pub fn in_tray(&self, p: [f64; 3], out_m: f64) -> bool {
        let x0 = self.front_x_m - out_m;
        let floor = TABLE_TOP_Z_M + self.floor_m;
        p[0] > x0
            && p[0] < x0 + self.inner_length_m
            && (p[1] - self.center_y_m).abs() < self.inner_half_width_m
            && p[2] > floor
            && p[2] < floor + self.wall_height_m
    }
}

// The drawer's geometry holds together: the tray (with its walls) fits the cabinet, it opens
// within its travel, its walls and the cube pass under the cabinet's top panel.
const _: () = assert!(DRAWER.inner_length_m + 0.016 < DRAWER.depth_m);
const _: () = assert!(DRAWER.open_m < DRAWER.travel_m);
const _: () = assert!(DRAWER.floor_m + DRAWER.wall_height_m < DRAWER.panel_m);
const _: () = assert!(DRAWER.floor_m + 2.0 * 0.02 < DRAWER.panel_m);

/// The drawer task's cabinet and drawer.
pub const DRAWER: Drawer = Drawer {
    front_x_m: 0.44,
    depth_m: 0.20,
    center_y_m: 0.14,
    inner_half_width_m: 0.075,
    inner_length_m: 0.16,
    wall_height_m: 0.06,
    floor_m: 0.008,
    panel_m: 0.075,
    travel_m: 0.15,
    damping: 4.0,
    friction_n: 1.5,
    handle_ahead_m: 0.045,
    handle_radius_m: 0.011,
    handle_half_height_m: 0.04,
    open_m: 0.11,
    shut_within_m: 0.01,
};

const DRAWER_OBJECTS: [TaskObject; 2] = [
    TaskObject {
        name: "cube",
        shape: Shape::Box {
            half_m: [0.02, 0.02, 0.02],
        },
        mass_kg: 0.05,
        rgba: [0.85, 0.25, 0.2, 1.0],
        start_xy_m: [0.30, -0.16],
        target_xy_m: [0.0, 0.0], // in the drawer: wherever it is, see Drawer::in_tray
        target_surface_z_m: TABLE_TOP_Z_M + DRAWER.floor_m,
    },
    // The drawer itself (its handle), on its slide: it must end shut.
    TaskObject {
        name: "drawer",
        shape: Shape::Cylinder {
            radius_m: DRAWER.handle_radius_m,
            half_height_m: DRAWER.handle_half_height_m,
        },
        mass_kg: 0.4,
        rgba: [0.55, 0.4, 0.3, 1.0],
        start_xy_m: [DRAWER.front_x_m - DRAWER.handle_ahead_m, DRAWER.center_y_m],
        target_xy_m: [DRAWER.front_x_m - DRAWER.handle_ahead_m, DRAWER.center_y_m],
        target_surface_z_m: TABLE_TOP_Z_M,
    },
];

/// Where arm 1 of the dual-arm task stands, in arm 0's base frame: beside arm 0 on its left,
/// facing the same way, metres.
pub const ARM1_BASE_M: [f64; 3] = [0.0, 0.76, 0.0];

/// The dual-arm task: a container with a handle on each end, lifted off one table and set
/// down on a second, higher one across a gap. Base-frame x is the carry's direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carry {
    /// The first table (where the container starts): near and far edge, x.
    pub table_a_x_m: [f64; 2],
    /// The second table (where it must end): near and far edge, x.
    pub table_b_x_m: [f64; 2],
    /// How much higher the second table's top is than the first's, metres.
    pub table_b_rise_m: f64,
    /// The container's half sizes (x, y, z) without its handles, metres.
    pub container_half_m: [f64; 3],
    /// Each handle: an upright bar of this radius standing on an end wall, metres.
    pub handle_radius_m: f64,
    /// Half the handle's height.
    pub handle_half_height_m: f64,
    /// The container counts as set down when its centre is within this of the target in x
    /// and y (then it stands wholly on the second table), metres.
    pub tolerance_m: f64,
    /// ... and tilted at most this much, degrees.
    pub max_tilt_deg: f64,
}

impl Carry {
    /// The second table's top, base frame z.
    pub fn table_b_top_z_m(&self) -> f64 {
        TABLE_TOP_Z_M + self.table_b_rise_m
    }

    /// Handle `arm`'s centre relative to the container's centre (arm 0 takes the handle on
    /// its side, -y; arm 1 the one on the +y end).
    pub fn handle_offset_m(&self, arm: usize) -> [f64; 3] {
        let [_, hy, hz] = self.container_half_m;
        let side = if arm == 0 { -1.0 } else { 1.0 };
        [0.0, side * hy, hz + self.handle_half_height_m]
    }
}

/// The dual-arm task's tables and container.
pub const CARRY: Carry = Carry {
    table_a_x_m: [0.08, 0.33],
    table_b_x_m: [0.38, 0.64],
    table_b_rise_m: 0.03,
    container_half_m: [0.06, 0.20, 0.045],
    handle_radius_m: 0.011,
    handle_half_height_m: 0.04,
    tolerance_m: 0.02,
    max_tilt_deg: 10.0,
};

const CONTAINER: [TaskObject; 1] = [TaskObject {
    name: "container",
    shape: Shape::Box {
        half_m: CARRY.container_half_m,
    },
    mass_kg: 0.6,
    rgba: [0.35, 0.5, 0.65, 1.0],
    start_xy_m: [0.24, ARM1_BASE_M[1] / 2.0],
    target_xy_m: [0.46, ARM1_BASE_M[1] / 2.0],
    target_surface_z_m: TABLE_TOP_Z_M + CARRY.table_b_rise_m,
}];

/// How far along a task is, from the simulation's object poses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Progress {
    /// The task is done.
    pub done: bool,
    /// Objects where they must be (pick-and-place: resting in their zone; peg: inserted).
    pub objects_done: usize,
    /// Objects in the task.
    pub objects: usize,
    /// Per object: its distance from its target (x, y), metres.
    pub distance_m: Vec<f64>,
    /// Peg in hole: how deep the peg's bottom is below the block's top, metres.
    pub insertion_m: Option<f64>,
    /// Dual arm: how far the container is tilted from upright, degrees.
    pub tilt_deg: Option<f64>,
    /// Drawer: how far the drawer is out, metres.
    pub drawer_out_m: Option<f64>,
}

impl Task {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::Lift => "lift",
            Task::PickAndPlace => "pick-and-place",
            Task::PegInHole => "peg-in-hole",
            Task::DualArm => "dual-arm",
            Task::Drawer => "drawer",
        }
    }

    /// Its free objects, in the order the arm state reports them.
    pub fn objects(self) -> &'static [TaskObject] {
        match self {
            Task::Lift => &LIFT,
            Task::PickAndPlace => &PICK_AND_PLACE,
            Task::PegInHole => &PEG,
            Task::DualArm => &CONTAINER,
            Task::Drawer => &DRAWER_OBJECTS,
        }
    }

    /// Its fixed socket, if it has one.
    pub fn hole(self) -> Option<Hole> {
        (self == Task::PegInHole).then_some(HOLE)
    }

    /// How many arms it needs.
    pub fn arms(self) -> usize {
        if self == Task::DualArm {
            2
        } else {
            1
        }
    }

    /// Where arm 0's end effector starts (base frame, gripper down): above the middle of the
    /// work. In the dual-arm task arm 1 starts at its mirror image across the line midway
    /// between the arms ([`mirror_for_arm1`]): above its handle.
    pub fn start_ee_m(self) -> Option<[f64; 3]> {
        match self {
            Task::Lift => None,
            Task::PickAndPlace => Some([0.36, -0.10, 0.02]),
            Task::PegInHole => Some([0.34, -0.02, 0.02]),
            // a little beyond the handle and above it: reaching back for it leaves the
            // operator's hands room for the carry towards the camera
            Task::Drawer => Some([0.34, 0.0, 0.06]),
            Task::DualArm => {
                let c = CONTAINER[0].start_m();
                let h = CARRY.handle_offset_m(0);
                Some([c[0] + 0.05, c[1] + h[1], c[2] + h[2] + 0.08])
            }
        }
    }

    /// Whether `object` with its centre at `pos_m` (arm 0's base frame) is where this task
    /// wants it: in its zone and resting (pick and place), in the socket at least
    /// [`INSERTION_DEPTH_M`] deep (peg in hole). What the other tasks want takes more than one
    /// object's position (the container's tilt, the drawer): false there.
    pub fn in_place(self, object: &TaskObject, pos_m: [f64; 3]) -> bool {
        let [tx, ty] = object.target_xy_m;
        let (dx, dy) = (pos_m[0] - tx, pos_m[1] - ty);
        match self {
            Task::PickAndPlace => {
                dx.abs() <= ZONE_HALF_M
                    && dy.abs() <= ZONE_HALF_M
                    && pos_m[2] <= object.target_m()[2] + RESTING_TOLERANCE_M
            }
            // Only a peg inside the socket can be this low this close to its axis.
            Task::PegInHole => {
                dx.abs() <= HOLE.inner_half_m
                    && dy.abs() <= HOLE.inner_half_m
                    && insertion_m(object, pos_m) >= INSERTION_DEPTH_M
            }
            Task::Lift | Task::Drawer | Task::DualArm => false,
        }
    }

    /// How far along the task is, given the simulation's object poses (arm 0's base frame).
    pub fn progress(self, objects: &[ObjectPose]) -> Progress {
        if self == Task::Drawer {
            return drawer_progress(objects);
        }
        let specs = self.objects();
        let mut distance = Vec::with_capacity(specs.len());
        let mut done = 0;
        let mut insertion = None;
        let mut tilt_deg = None;
        for (spec, pose) in specs.iter().zip(objects) {
            let p = pose.pos_m;
            let [tx, ty] = spec.target_xy_m;
            let (dx, dy) = (p[0] - tx, p[1] - ty);
            distance.push((dx * dx + dy * dy).sqrt());
            let ok = match self {
                Task::Lift | Task::Drawer => false, // the drawer: see drawer_progress
                Task::PickAndPlace => self.in_place(spec, p),
                Task::DualArm => {
                    let [_, x, y, _] = pose.quat_wxyz;
                    // the angle between the container's z axis and the world's
                    let up_z = 1.0 - 2.0 * (x * x + y * y);
                    let tilt = up_z.clamp(-1.0, 1.0).acos().to_degrees();
                    tilt_deg = Some(tilt);
                    dx.abs() <= CARRY.tolerance_m
                        && dy.abs() <= CARRY.tolerance_m
                        && p[2] <= spec.target_m()[2] + RESTING_TOLERANCE_M
                        && tilt <= CARRY.max_tilt_deg
                }
                Task::PegInHole => {
                    insertion = Some(insertion_m(spec, p));
                    self.in_place(spec, p)
                }
            };
            done += usize::from(ok);
        }
        Progress {
            done: !specs.is_empty() && done == specs.len() && objects.len() >= specs.len(),
            objects_done: done,
            objects: specs.len(),
            distance_m: distance,
            insertion_m: insertion,
            tilt_deg,
            drawer_out_m: None,
        }
    }
}

/// The drawer task: done when the drawer is shut with the cube in its tray.
fn drawer_progress(objects: &[ObjectPose]) -> Progress {
    let out = objects.get(1).map(|h| DRAWER.out_m(h.pos_m));
    let cube_in = match (objects.first(), out) {
        (Some(c), Some(out)) => DRAWER.in_tray(c.pos_m, out),
        _ => false,
    };
    let shut = out.is_some_and(|o| o <= DRAWER.shut_within_m);
    // distances: the cube from the tray's middle, the drawer from shut
    let distance = match (objects.first(), out) {
        (Some(c), Some(out)) => {
            let mid_x = DRAWER.front_x_m - out + DRAWER.inner_length_m / 2.0;
            vec![
                ((c.pos_m[0] - mid_x).powi(2) + (c.pos_m[1] - DRAWER.center_y_m).powi(2)).sqrt(),
                out.max(0.0),
            ]
        }
        _ => Vec::new(),
    };
    Progress {
        done: cube_in && shut,
        objects_done: usize::from(cube_in) + usize::from(shut),
        objects: 2,
        distance_m: distance,
        insertion_m: None,
        tilt_deg: None,
        drawer_out_m: out,
    }
}

/// Arm 0's point `p` (its base frame) mirrored across the line midway between the dual-arm
/// task's arms, in arm 1's base frame (the arms stand side by side, facing the same way: the
/// mirror of `y` about `ARM1_BASE_M[1] / 2`, less arm 1's offset, is `-y`). Its own inverse.
pub fn mirror_for_arm1(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[1], p[2]]
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(p: [f64; 3]) -> ObjectPose {
        ObjectPose {
            pos_m: p,
            quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }

    #[test]
    fn every_pick_and_place_object_travels_at_least_60_cm_and_none_starts_placed() {
        for o in Task::PickAndPlace.objects() {
            assert!(o.carry_m() >= 0.6, "{} is carried {:.3} m", o.name, o.carry_m());
        }
        let start: Vec<_> = Task::PickAndPlace
            .objects()
            .iter()
            .map(|o| at(o.start_m()))
            .collect();
        let p = Task::PickAndPlace.progress(&start);
        assert!(!p.done);
        assert_eq!(p.objects_done, 0);
    }

    #[test]
    fn placed_means_resting_in_the_zone_not_held_above_it() {
        let objs = Task::PickAndPlace.objects();
        let mut poses: Vec<_> = objs.iter().map(|o| at(o.target_m())).collect();
        assert!(Task::PickAndPlace.progress(&poses).done);
        poses[1].pos_m[2] += 0.05; // still in the gripper
        let p = Task::PickAndPlace.progress(&poses);
        assert!(!p.done);
        assert_eq!(p.objects_done, 2);
        poses[1] = at(objs[1].target_m());
        poses[1].pos_m[0] += ZONE_HALF_M + 0.005; // just outside its zone
        assert!(!Task::PickAndPlace.progress(&poses).done);
    }

    #[test]
    fn a_peg_counts_only_inside_the_socket_and_deep_enough() {
        let peg = Task::PegInHole.objects()[0];
        let half = peg.shape.half_height_m();
        // standing on the table at the start: lower than an inserted peg, but not in the hole
        assert!(!Task::PegInHole.progress(&[at(peg.start_m())]).done);
        let [x, y] = HOLE.center_xy_m;
        let deep = HOLE.top_z_m() - INSERTION_DEPTH_M + half - 0.001;
        let p = Task::PegInHole.progress(&[at([x + 0.0005, y, deep])]);
        assert!(p.done, "{p:?}");
        let shallow = HOLE.top_z_m() - 0.01 + half;
        assert!(!Task::PegInHole.progress(&[at([x, y, shallow])]).done);
        assert!(!Task::PegInHole.progress(&[]).done, "no state: not done");
    }

    #[test]
    fn the_drawer_counts_only_shut_with_the_cube_inside() {
        let handle = DRAWER.handle_shut_m();
        let cube = Task::Drawer.objects()[0];
        let shut_with = |c: [f64; 3], out: f64| {
            let h = [handle[0] - out, handle[1], handle[2]];
            Task::Drawer.progress(&[at(c), at(h)])
        };
        assert!(!shut_with(cube.start_m(), 0.0).done, "the cube on the table");
        // in the tray of the open drawer, then shut with it
        let open = DRAWER.open_m + 0.01;
        let inside_open = DRAWER.cube_target_m(open, 0.02);
        assert!(DRAWER.in_tray(inside_open, open));
        assert!(
            inside_open[0] < DRAWER.front_x_m,
            "put in where the cabinet does not cover it"
        );
        let p = shut_with(inside_open, open);
        assert!(!p.done && p.objects_done == 1, "open: {p:?}");
        let inside_shut = [inside_open[0] + open, inside_open[1], inside_open[2]];
        let p = shut_with(inside_shut, 0.0);
        assert!(p.done, "{p:?}");
        assert!(p.drawer_out_m.unwrap().abs() < 1e-9);
        // shut, the cube left on top of the cabinet or beside it
        assert!(!shut_with([inside_shut[0], inside_shut[1], inside_shut[2] + 0.09], 0.0).done);
        assert!(!shut_with([inside_shut[0], inside_shut[1] + 0.1, inside_shut[2]], 0.0).done);
    }

    #[test]
    fn the_container_counts_only_set_down_upright_and_wholly_on_the_second_table() {
        let c = Task::DualArm.objects()[0];
        assert!(!Task::DualArm.progress(&[at(c.start_m())]).done);
        // the start stands wholly on the first table, the target wholly on the second
        let half_x = CARRY.container_half_m[0];
        assert!(
            c.start_m()[0] - half_x >= CARRY.table_a_x_m[0]
                && c.start_m()[0] + half_x <= CARRY.table_a_x_m[1]
        );
        for dx in [-CARRY.tolerance_m, CARRY.tolerance_m] {
            let x = c.target_m()[0] + dx;
            assert!(x - half_x >= CARRY.table_b_x_m[0] && x + half_x <= CARRY.table_b_x_m[1]);
        }
        let mut down = at(c.target_m());
        assert!(Task::DualArm.progress(&[down]).done);
        // still held above it
        let mut held = down;
        held.pos_m[2] += 0.03;
        assert!(!Task::DualArm.progress(&[held]).done);
        // set down tilted by 20 degrees (on the table's edge)
        let half = 10f64.to_radians();
        down.quat_wxyz = [half.cos(), half.sin(), 0.0, 0.0];
        let p = Task::DualArm.progress(&[down]);
        assert!(!p.done && (p.tilt_deg.unwrap() - 20.0).abs() < 1e-6, "{p:?}");
        // the mirror image of arm 0's handle is arm 1's handle, in arm 1's frame
        let h0 = CARRY.handle_offset_m(0);
        let h1 = CARRY.handle_offset_m(1);
        let s = c.start_m();
        let p0 = [s[0] + h0[0], s[1] + h0[1], s[2] + h0[2]];
        let p1 = [s[0] + h1[0], s[1] + h1[1] - ARM1_BASE_M[1], s[2] + h1[2]];
        let m = mirror_for_arm1(p0);
        assert!((0..3).all(|i| (m[i] - p1[i]).abs() < 1e-12), "{m:?} vs {p1:?}");
    }
}
