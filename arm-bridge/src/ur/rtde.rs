//! Universal Robots' Real-Time Data Exchange (RTDE, TCP 30004, protocol version 2) as the
//! controller speaks it and ur-rtde's clients expect it: packages `[size u16][type u8]
//! payload` (big-endian, size with the header); the client asks for the protocol version and
//! the controller's version, sets up an output recipe (a frequency and variable names; the
//! controller answers each name's type, or `NOT_FOUND`) and input recipes (`IN_USE` where
//! another client writes that variable), starts, and then data packages flow: the outputs at
//! the recipe's frequency, the inputs whenever the client writes them. Only bytes and types
//! here: `serve-ur` and the UR driver build on it.

/// RTDE's port.
pub const PORT: u16 = 30004;
/// The protocol version spoken.
pub const PROTOCOL_VERSION: u16 = 2;

/// Package types.
pub mod package {
    /// Request protocol version (u16) -> accepted (u8).
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    /// Get the controller's version -> major, minor, bugfix, build (u32 each).
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    /// A text message (level, source, text).
    pub const TEXT_MESSAGE: u8 = b'M';
    /// Data: recipe id (u8), then the recipe's values.
    pub const DATA_PACKAGE: u8 = b'U';
    /// Set up outputs: frequency (f64), names -> recipe id, types.
    pub const SETUP_OUTPUTS: u8 = b'O';
    /// Set up inputs: names -> recipe id, types.
    pub const SETUP_INPUTS: u8 = b'I';
    /// Start the outputs -> accepted.
    pub const START: u8 = b'S';
    /// Pause the outputs -> accepted.
    pub const PAUSE: u8 = b'P';
}

/// RTDE's value types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// `BOOL`: one byte.
    Bool,
    /// `UINT8`.
    Uint8,
    /// `UINT32`.
    Uint32,
    /// `UINT64`.
    Uint64,
    /// `INT32`.
    Int32,
    /// `DOUBLE`.
    Double,
    /// `VECTOR3D`: three doubles.
    Vector3d,
    /// `VECTOR6D`: six doubles.
    Vector6d,
    /// `VECTOR6INT32`.
    Vector6Int32,
    /// `VECTOR6UINT32`.
    Vector6Uint32,
}

impl Type {
    /// The name the controller answers with.
    pub fn name(self) -> &'static str {
        match self {
            Type::Bool => "BOOL",
            Type::Uint8 => "UINT8",
            Type::Uint32 => "UINT32",
            Type::Uint64 => "UINT64",
            Type::Int32 => "INT32",
            Type::Double => "DOUBLE",
            Type::Vector3d => "VECTOR3D",
            Type::Vector6d => "VECTOR6D",
            Type::Vector6Int32 => "VECTOR6INT32",
            Type::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// The type of a name the controller answered with.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "BOOL" => Type::Bool,
            "UINT8" => Type::Uint8,
            "UINT32" => Type::Uint32,
            "UINT64" => Type::Uint64,
            "INT32" => Type::Int32,
            "DOUBLE" => Type::Double,
            "VECTOR3D" => Type::Vector3d,
            "VECTOR6D" => Type::Vector6d,
            "VECTOR6INT32" => Type::Vector6Int32,
            "VECTOR6UINT32" => Type::Vector6Uint32,
            _ => return None,
        })
    }

    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            Type::Bool | Type::Uint8 => 1,
            Type::Uint32 | Type::Int32 => 4,
            Type::Uint64 | Type::Double => 8,
            Type::Vector3d => 24,
            Type::Vector6d => 48,
            Type::Vector6Int32 | Type::Vector6Uint32 => 24,
        }
    }

    /// Numbers in a value of this type.
    pub fn count(self) -> usize {
        match self {
            Type::Vector3d => 3,
            Type::Vector6d | Type::Vector6Int32 | Type::Vector6Uint32 => 6,
            _ => 1,
        }
    }
}

/// The controller's output variables this server knows (UR's RTDE guide, e-Series 5.x), and
/// their types; registers are matched by prefix.
const OUTPUTS: &[(&str, Type)] = &[
    ("timestamp", Type::Double),
    ("target_q", Type::Vector6d),
    ("target_qd", Type::Vector6d),
    ("target_qdd", Type::Vector6d),
    ("target_current", Type::Vector6d),
    ("target_moment", Type::Vector6d),
    ("actual_q", Type::Vector6d),
    ("actual_qd", Type::Vector6d),
    ("actual_current", Type::Vector6d),
    ("joint_control_output", Type::Vector6d),
    ("actual_TCP_pose", Type::Vector6d),
    ("actual_TCP_speed", Type::Vector6d),
    ("actual_TCP_force", Type::Vector6d),
    ("target_TCP_pose", Type::Vector6d),
    ("target_TCP_speed", Type::Vector6d),
    ("actual_digital_input_bits", Type::Uint64),
    ("joint_temperatures", Type::Vector6d),
    ("actual_execution_time", Type::Double),
    ("robot_mode", Type::Int32),
    ("joint_mode", Type::Vector6Int32),
    ("safety_mode", Type::Int32),
    ("safety_status", Type::Int32),
    ("actual_tool_accelerometer", Type::Vector3d),
    ("speed_scaling", Type::Double),
    ("target_speed_fraction", Type::Double),
    ("actual_momentum", Type::Double),
    ("actual_main_voltage", Type::Double),
    ("actual_robot_voltage", Type::Double),
    ("actual_robot_current", Type::Double),
    ("actual_joint_voltage", Type::Vector6d),
    ("actual_digital_output_bits", Type::Uint64),
    ("runtime_state", Type::Uint32),
    ("elbow_position", Type::Vector3d),
    ("elbow_velocity", Type::Vector3d),
    ("robot_status_bits", Type::Uint32),
    ("safety_status_bits", Type::Uint32),
    ("analog_io_types", Type::Uint32),
    ("standard_analog_input0", Type::Double),
    ("standard_analog_input1", Type::Double),
    ("standard_analog_output0", Type::Double),
    ("standard_analog_output1", Type::Double),
    ("io_current", Type::Double),
    ("tool_mode", Type::Uint32),
    ("tool_analog_input_types", Type::Uint32),
    ("tool_analog_input0", Type::Double),
    ("tool_analog_input1", Type::Double),
    ("tool_output_voltage", Type::Int32),
    ("tool_output_current", Type::Double),
    ("tool_temperature", Type::Double),
    ("tcp_force_scalar", Type::Double),
    ("output_bit_registers0_to_31", Type::Uint32),
    ("output_bit_registers32_to_63", Type::Uint32),
    ("payload", Type::Double),
    ("payload_cog", Type::Vector3d),
    ("payload_inertia", Type::Vector6d),
    ("script_control_line", Type::Uint32),
    ("ft_raw_wrench", Type::Vector6d),
    ("joint_position_deviation_ratio", Type::Double),
    ("collision_detection_ratio", Type::Double),
    ("time_scale_source", Type::Int32),
];

/// The controller's input variables (what a client may write).
const INPUTS: &[(&str, Type)] = &[
    ("speed_slider_mask", Type::Uint32),
    ("speed_slider_fraction", Type::Double),
    ("standard_digital_output_mask", Type::Uint8),
    ("standard_digital_output", Type::Uint8),
    ("configurable_digital_output_mask", Type::Uint8),
    ("configurable_digital_output", Type::Uint8),
    ("tool_digital_output_mask", Type::Uint8),
    ("tool_digital_output", Type::Uint8),
    ("standard_analog_output_mask", Type::Uint8),
    ("standard_analog_output_type", Type::Uint8),
    ("standard_analog_output_0", Type::Double),
    ("standard_analog_output_1", Type::Double),
    ("input_bit_registers0_to_31", Type::Uint32),
    ("input_bit_registers32_to_63", Type::Uint32),
    ("external_force_torque", Type::Vector6d),
];

/// A register's type by its name: `{input,output}_{int,double,bit}_register_N` (int and
/// double 0..47, bit 64..127).
fn register_type(name: &str) -> Option<Type> {
    let rest = name
        .strip_prefix("input_")
        .or_else(|| name.strip_prefix("output_"))?;
    let (kind, n) = rest.split_once("_register_")?;
    let n: u32 = n.parse().ok()?;
    match kind {
        "int" if n <= 47 => Some(Type::Int32),
        "double" if n <= 47 => Some(Type::Double),
        "bit" if (64..=127).contains(&n) => Some(Type::Bool),
        _ => None,
    }
}

/// An output variable's type (the controller answers `NOT_FOUND` for `None`). The input
/// registers are outputs too (a client may read back what is written).
pub fn output_type(name: &str) -> Option<Type> {
    OUTPUTS
        .iter()
        .chain(INPUTS)
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .or_else(|| register_type(name))
}

/// An input variable's type (`NOT_FOUND` for `None`; output registers are not inputs).
pub fn input_type(name: &str) -> Option<Type> {
    INPUTS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .or_else(|| register_type(name).filter(|_| name.starts_with("input_")))
}

/// A package's bytes: size, type, payload.
pub fn encode(kind: u8, payload: &[u8]) -> Vec<u8> {
    let size = (3 + payload.len()) as u16;
    let mut out = Vec::with_capacity(size as usize);
    out.extend_from_slice(&size.to_be_bytes());
    out.push(kind);
    out.extend_from_slice(payload);
    out
}

/// Cuts packages out of a TCP byte stream.
#[derive(Debug, Default)]
pub struct PackageBuffer {
    bytes: Vec<u8>,
}

impl PackageBuffer {
    /// Takes bytes read from the socket.
    pub fn push(&mut self, b: &[u8]) {
        self.bytes.extend_from_slice(b);
    }

    /// The next whole package (type, payload); `Err` for a size below the header's.
    pub fn next_package(&mut self) -> Result<Option<(u8, Vec<u8>)>, String> {
        if self.bytes.len() < 3 {
            return Ok(None);
        }
        let size = usize::from(u16::from_be_bytes([self.bytes[0], self.bytes[1]]));
        if size < 3 {
            return Err(format!("an RTDE package of {size} bytes (the header alone is 3)"));
        }
        if self.bytes.len() < size {
            return Ok(None);
        }
        let kind = self.bytes[2];
        let payload = self.bytes[3..size].to_vec();
        self.bytes.drain(..size);
        Ok(Some((kind, payload)))
    }
}

/// One variable's value: its numbers (integers carried exactly in f64 up to 2^53).
pub type Value = [f64; 6];

/// Appends `value` as `t` (big-endian).
pub fn put(out: &mut Vec<u8>, t: Type, value: &Value) {
    for &v in value.iter().take(t.count()) {
        match t {
            Type::Bool => out.push(u8::from(v != 0.0)),
            Type::Uint8 => out.push(v as u8),
            Type::Uint32 | Type::Vector6Uint32 => out.extend_from_slice(&(v as u32).to_be_bytes()),
            Type::Int32 | Type::Vector6Int32 => out.extend_from_slice(&(v as i32).to_be_bytes()),
            Type::Uint64 => out.extend_from_slice(&(v as u64).to_be_bytes()),
            Type::Double | Type::Vector3d | Type::Vector6d => out.extend_from_slice(&v.to_be_bytes()),
        }
    }
}

/// Reads a value of type `t` at the start of `b`; `None` when `b` is short.
pub fn take(b: &[u8], t: Type) -> Option<Value> {
    if b.len() < t.size() {
        return None;
    }
    let mut v = [0.0; 6];
    let each = t.size() / t.count();
    for (i, slot) in v.iter_mut().take(t.count()).enumerate() {
        let c = &b[i * each..(i + 1) * each];
        *slot = match t {
            Type::Bool | Type::Uint8 => f64::from(c[0]),
            Type::Uint32 | Type::Vector6Uint32 => f64::from(u32::from_be_bytes([c[0], c[1], c[2], c[3]])),
            Type::Int32 | Type::Vector6Int32 => f64::from(i32::from_be_bytes([c[0], c[1], c[2], c[3]])),
            Type::Uint64 => u64::from_be_bytes(c.try_into().ok()?) as f64,
            Type::Double | Type::Vector3d | Type::Vector6d => f64::from_be_bytes(c.try_into().ok()?),
        };
    }
    Some(v)
}

/// A recipe: its variables and their types.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    /// Variable names, in order.
    pub names: Vec<String>,
    /// Their types.
    pub types: Vec<Type>,
}

impl Recipe {
    /// Bytes of one data package's values.
    pub fn size(&self) -> usize {
        self.types.iter().map(|t| t.size()).sum()
    }

    /// Decodes a data package's values (after the recipe id).
    pub fn decode(&self, b: &[u8]) -> Result<Vec<Value>, String> {
        if b.len() != self.size() {
            return Err(format!(
                "a data package of {} bytes for a recipe of {} ({})",
                b.len(),
                self.size(),
                self.names.join(",")
            ));
        }
        let mut at = 0;
        let mut out = Vec::with_capacity(self.types.len());
        for t in &self.types {
            out.push(take(&b[at..], *t).ok_or("short")?);
            at += t.size();
        }
        Ok(out)
    }

    /// Encodes values (in the recipe's order) after the recipe id.
    pub fn encode(&self, id: u8, values: &[Value]) -> Vec<u8> {
        let mut p = Vec::with_capacity(1 + self.size());
        p.push(id);
        for (t, v) in self.types.iter().zip(values) {
            put(&mut p, *t, v);
        }
        encode(package::DATA_PACKAGE, &p)
    }
}

/// The controller's answer to an output setup: the recipe id (0 = refused) and each name's
/// type or `NOT_FOUND`.
pub fn setup_answer(
    id: u8,
    names: &[&str],
    lookup: impl Fn(&str) -> Option<Type>,
) -> (Vec<u8>, Option<Recipe>) {
    let types: Vec<Option<Type>> = names.iter().map(|n| lookup(n)).collect();
    let text: Vec<&str> = types.iter().map(|t| t.map_or("NOT_FOUND", Type::name)).collect();
    let ok = types.iter().all(Option::is_some);
    let mut p = vec![if ok { id } else { 0 }];
    p.extend_from_slice(text.join(",").as_bytes());
    let recipe = ok.then(|| Recipe {
        names: names.iter().map(|s| (*s).to_owned()).collect(),
        types: types.into_iter().flatten().collect(),
    });
    (p, recipe)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variables_have_the_controllers_types() {
        assert_eq!(output_type("actual_TCP_pose"), Some(Type::Vector6d));
        assert_eq!(output_type("output_int_register_0"), Some(Type::Int32));
        assert_eq!(output_type("input_double_register_47"), Some(Type::Double));
        assert_eq!(output_type("output_int_register_48"), None);
        assert_eq!(output_type("no_such_variable"), None);
        assert_eq!(input_type("input_int_register_0"), Some(Type::Int32));
        assert_eq!(input_type("output_int_register_0"), None);
        assert_eq!(input_type("input_bit_register_64"), Some(Type::Bool));
        assert_eq!(Type::parse("VECTOR6INT32"), Some(Type::Vector6Int32));
    }

    #[test]
    fn a_recipe_round_trips_its_values_and_packages_are_cut_from_a_stream() {
        let names = ["timestamp", "actual_q", "robot_mode", "robot_status_bits", "nope"];
        let (answer, recipe) = setup_answer(1, &names, output_type);
        assert_eq!(answer[0], 0);
        assert!(String::from_utf8_lossy(&answer[1..]).ends_with("UINT32,NOT_FOUND"));
        assert!(recipe.is_none());
        let (answer, recipe) = setup_answer(2, &names[..4], output_type);
        assert_eq!(&answer[1..], b"DOUBLE,VECTOR6D,INT32,UINT32");
        let recipe = recipe.unwrap();
        let values = [
            [1.5, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.1, -0.2, 0.3, -0.4, 0.5, -0.6],
            [7.0; 6],
            [3.0; 6],
        ];
        let bytes = recipe.encode(2, &values);
        let mut buf = PackageBuffer::default();
        buf.push(&bytes[..10]);
        assert_eq!(buf.next_package().unwrap(), None);
        buf.push(&bytes[10..]);
        let (kind, payload) = buf.next_package().unwrap().unwrap();
        assert_eq!((kind, payload[0]), (package::DATA_PACKAGE, 2));
        let back = recipe.decode(&payload[1..]).unwrap();
        assert_eq!(back[1], values[1]);
        assert_eq!(back[2][0], 7.0);
        assert_eq!(back[0][0], 1.5);
        let mut bad = PackageBuffer::default();
        bad.push(&[0, 1, b'U']);
        assert!(bad.next_package().is_err());
    }
}
