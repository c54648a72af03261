//! b-CAP messages: function ids, HRESULTs, requests and replies.
//!
//! A frame carries `serial`, `reserved` and one 32-bit `id`: the function id
//! in a request, the HRESULT in a reply (protocol reference, section 2). The
//! wire does not say which one a frame is; each side knows what it expects,
//! so [`Request`] and [`Reply`] are separate types and
//! [`super::codec`] has one decoder for each.

use std::fmt;

use super::variant::Variant;

/// A COM-style result code, as carried in a reply's `id` field.
///
/// Negative values (top bit set) are failures. Constants marked `[3P]`
/// come from third-party code, not from Denso documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Hresult(pub i32);

/// Reinterprets a hex HRESULT literal as the `i32` on the wire.
const fn hr(code: u32) -> Hresult {
    Hresult(code as i32)
}

impl Hresult {
    /// `S_OK` (0x00000000).
    pub const S_OK: Hresult = hr(0x0000_0000);
    /// `S_FALSE` (0x00000001).
    pub const S_FALSE: Hresult = hr(0x0000_0001);
    /// `S_EXECUTING` (0x00000900): "still working" heartbeat, argc 0.
    pub const S_EXECUTING: Hresult = hr(0x0000_0900);
    /// `S_BUF_FULL` (0x0F200501): success with warning, slave buffer full.
    pub const S_BUF_FULL: Hresult = hr(0x0F20_0501);
    /// `E_BUF_FULL` (0x83201483): slave buffer full (mode 0).
    pub const E_BUF_FULL: Hresult = hr(0x8320_1483);
    /// `E_TIMEOUT` (0x80000900): raised locally by Denso's client.
    pub const E_TIMEOUT: Hresult = hr(0x8000_0900);
    /// `E_NOT_CONNECTED` (0x80000902).
    pub const E_NOT_CONNECTED: Hresult = hr(0x8000_0902);
    /// `E_MAX_OBJECT` (0x80000905): over 1000 objects per connection.
    pub const E_MAX_OBJECT: Hresult = hr(0x8000_0905);
    /// `E_TOO_MUCH_DATA` (0x80000909): frame larger than the UDP maximum.
    pub const E_TOO_MUCH_DATA: Hresult = hr(0x8000_0909);
    /// `E_MAX_CONNECT` (0x8000090B): over 20 UDP peers.
    pub const E_MAX_CONNECT: Hresult = hr(0x8000_090B);
    /// `E_NOTIMPL` (0x80004001): function id known, no handler.
    pub const E_NOTIMPL: Hresult = hr(0x8000_4001);
    /// `E_FAIL` (0x80004005).
    pub const E_FAIL: Hresult = hr(0x8000_4005);
    /// `E_ACCESSDENIED` (0x80070005).
    pub const E_ACCESSDENIED: Hresult = hr(0x8007_0005);
    /// `E_HANDLE` (0x80070006): unknown object handle.
    pub const E_HANDLE: Hresult = hr(0x8007_0006);
    /// `E_INVALIDARG` (0x80070057): bad argument or unknown function id.
    pub const E_INVALIDARG: Hresult = hr(0x8007_0057);
    /// `E_UNEXPECTED` (0x8000FFFF).
    pub const E_UNEXPECTED: Hresult = hr(0x8000_FFFF);
    /// `E_INVALIDPACKET` (0x80010000): malformed frame.
    pub const E_INVALIDPACKET: Hresult = hr(0x8001_0000);
    /// `E_BUSY_PROC` (0x809100AA): the server is still running an earlier call.
    pub const E_BUSY_PROC: Hresult = hr(0x8091_00AA);
    /// Command-value generation delay (0x84201482): a slvMove came too late
    /// and the robot left slave mode. `[3P]`
    pub const E_SLAVE_COMMAND_LATE: Hresult = hr(0x8420_1482);
    /// Not in slave mode (0x83500121). `[3P]`
    pub const E_NOT_IN_SLAVE_MODE: Hresult = hr(0x8350_0121);
    /// Motor is off (0x81501003). `[3P]`
    pub const E_MOTOR_OFF: Hresult = hr(0x8150_1003);
    /// Motor-on requested while the motor is turning off (0x8350106E). `[3P]`
    pub const E_MOTOR_TURNING_OFF: Hresult = hr(0x8350_106E);

    /// Command acceleration too large on `joint` (1-based, 1..=8):
    /// 0x8420404n. `[3P]` Out-of-range joints give `E_INVALIDARG`.
    pub const fn joint_acceleration_too_large(joint: u8) -> Hresult {
        if joint == 0 || joint > 8 {
            return Hresult::E_INVALIDARG;
        }
        hr(0x8420_4040 + joint as u32)
    }

    /// Command velocity too large on `joint` (1-based, 1..=8):
    /// 0x8420405n. `[3P]` Out-of-range joints give `E_INVALIDARG`.
    pub const fn joint_velocity_too_large(joint: u8) -> Hresult {
        if joint == 0 || joint > 8 {
            return Hresult::E_INVALIDARG;
        }
        hr(0x8420_4050 + joint as u32)
    }

    /// True for success codes (top bit clear), including `S_EXECUTING`.
    pub const fn is_success(self) -> bool {
        self.0 >= 0
    }

    /// True for failure codes (top bit set).
    pub const fn is_failure(self) -> bool {
        self.0 < 0
    }

    /// The code as the unsigned number usually printed in hex.
    pub const fn code(self) -> u32 {
        self.0 as u32
    }

    /// The symbolic name, when this is one of the named constants.
    pub fn name(self) -> Option<&'static str> {
        const NAMES: &[(Hresult, &str)] = &[
            (Hresult::S_OK, "S_OK"),
            (Hresult::S_FALSE, "S_FALSE"),
            (Hresult::S_EXECUTING, "S_EXECUTING"),
            (Hresult::S_BUF_FULL, "S_BUF_FULL"),
            (Hresult::E_BUF_FULL, "E_BUF_FULL"),
            (Hresult::E_TIMEOUT, "E_TIMEOUT"),
            (Hresult::E_NOT_CONNECTED, "E_NOT_CONNECTED"),
            (Hresult::E_MAX_OBJECT, "E_MAX_OBJECT"),
            (Hresult::E_TOO_MUCH_DATA, "E_TOO_MUCH_DATA"),
            (Hresult::E_MAX_CONNECT, "E_MAX_CONNECT"),
            (Hresult::E_NOTIMPL, "E_NOTIMPL"),
            (Hresult::E_FAIL, "E_FAIL"),
            (Hresult::E_ACCESSDENIED, "E_ACCESSDENIED"),
            (Hresult::E_HANDLE, "E_HANDLE"),
            (Hresult::E_INVALIDARG, "E_INVALIDARG"),
            (Hresult::E_UNEXPECTED, "E_UNEXPECTED"),
            (Hresult::E_INVALIDPACKET, "E_INVALIDPACKET"),
            (Hresult::E_BUSY_PROC, "E_BUSY_PROC"),
            (
                Hresult::E_SLAVE_COMMAND_LATE,
                "command-value generation delay",
            ),
            (Hresult::E_NOT_IN_SLAVE_MODE, "not in slave mode"),
            (Hresult::E_MOTOR_OFF, "motor is off"),
            (Hresult::E_MOTOR_TURNING_OFF, "motor turning off"),
        ];
        NAMES.iter().find(|(h, _)| *h == self).map(|(_, n)| *n)
    }
}

impl fmt::Display for Hresult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.name() {
            Some(name) => write!(f, "0x{:08X} ({name})", self.code()),
            None => write!(f, "0x{:08X}", self.code()),
        }
    }
}

macro_rules! func_ids {
    ($($name:ident = $id:literal => $c:literal,)*) => {
        /// b-CAP function ids 1..=137 (`bcap_funcid.h`), in Rust case.
        ///
        /// Each variant's doc holds the C name, for grep.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[non_exhaustive]
        #[repr(i32)]
        pub enum FuncId {
            $(
                #[doc = $c]
                $name = $id,
            )*
        }

        impl FuncId {
            /// The function for a wire id, or `None` outside 1..=137.
            pub const fn from_i32(id: i32) -> Option<FuncId> {
                match id {
                    $($id => Some(FuncId::$name),)*
                    _ => None,
                }
            }

            /// The C macro name, e.g. `"ID_ROBOT_EXECUTE"`.
            pub const fn c_name(self) -> &'static str {
                match self {
                    $(FuncId::$name => $c,)*
                }
            }
        }
    };
}

func_ids! {
    ServiceStart = 1 => "ID_SERVICE_START",
    ServiceStop = 2 => "ID_SERVICE_STOP",
    ControllerConnect = 3 => "ID_CONTROLLER_CONNECT",
    ControllerDisconnect = 4 => "ID_CONTROLLER_DISCONNECT",
    ControllerGetExtension = 5 => "ID_CONTROLLER_GETEXTENSION",
    ControllerGetFile = 6 => "ID_CONTROLLER_GETFILE",
    ControllerGetRobot = 7 => "ID_CONTROLLER_GETROBOT",
    ControllerGetTask = 8 => "ID_CONTROLLER_GETTASK",
    ControllerGetVariable = 9 => "ID_CONTROLLER_GETVARIABLE",
    ControllerGetCommand = 10 => "ID_CONTROLLER_GETCOMMAND",
    ControllerGetExtensionNames = 11 => "ID_CONTROLLER_GETEXTENSIONNAMES",
    ControllerGetFileNames = 12 => "ID_CONTROLLER_GETFILENAMES",
    ControllerGetRobotNames = 13 => "ID_CONTROLLER_GETROBOTNAMES",
    ControllerGetTaskNames = 14 => "ID_CONTROLLER_GETTASKNAMES",
    ControllerGetVariableNames = 15 => "ID_CONTROLLER_GETVARIABLENAMES",
    ControllerGetCommandNames = 16 => "ID_CONTROLLER_GETCOMMANDNAMES",
    ControllerExecute = 17 => "ID_CONTROLLER_EXECUTE",
    ControllerGetMessage = 18 => "ID_CONTROLLER_GETMESSAGE",
    ControllerGetAttribute = 19 => "ID_CONTROLLER_GETATTRIBUTE",
    ControllerGetHelp = 20 => "ID_CONTROLLER_GETHELP",
    ControllerGetName = 21 => "ID_CONTROLLER_GETNAME",
    ControllerGetTag = 22 => "ID_CONTROLLER_GETTAG",
    ControllerPutTag = 23 => "ID_CONTROLLER_PUTTAG",
    ControllerGetId = 24 => "ID_CONTROLLER_GETID",
    ControllerPutId = 25 => "ID_CONTROLLER_PUTID",
    ExtensionGetVariable = 26 => "ID_EXTENSION_GETVARIABLE",
    ExtensionGetVariableNames = 27 => "ID_EXTENSION_GETVARIABLENAMES",
    ExtensionExecute = 28 => "ID_EXTENSION_EXECUTE",
    ExtensionGetAttribute = 29 => "ID_EXTENSION_GETATTRIBUTE",
    ExtensionGetHelp = 30 => "ID_EXTENSION_GETHELP",
    ExtensionGetName = 31 => "ID_EXTENSION_GETNAME",
    ExtensionGetTag = 32 => "ID_EXTENSION_GETTAG",
    ExtensionPutTag = 33 => "ID_EXTENSION_PUTTAG",
    ExtensionGetId = 34 => "ID_EXTENSION_GETID",
    ExtensionPutId = 35 => "ID_EXTENSION_PUTID",
    ExtensionRelease = 36 => "ID_EXTENSION_RELEASE",
    FileGetFile = 37 => "ID_FILE_GETFILE",
    FileGetVariable = 38 => "ID_FILE_GETVARIABLE",
    FileGetFileNames = 39 => "ID_FILE_GETFILENAMES",
    FileGetVariableNames = 40 => "ID_FILE_GETVARIABLENAMES",
    FileExecute = 41 => "ID_FILE_EXECUTE",
    FileCopy = 42 => "ID_FILE_COPY",
    FileDelete = 43 => "ID_FILE_DELETE",
    FileMove = 44 => "ID_FILE_MOVE",
    FileRun = 45 => "ID_FILE_RUN",
    FileGetDateCreated = 46 => "ID_FILE_GETDATECREATED",
    FileGetDateLastAccessed = 47 => "ID_FILE_GETDATELASTACCESSED",
    FileGetDateLastModified = 48 => "ID_FILE_GETDATELASTMODIFIED",
    FileGetPath = 49 => "ID_FILE_GETPATH",
    FileGetSize = 50 => "ID_FILE_GETSIZE",
    FileGetType = 51 => "ID_FILE_GETTYPE",
    FileGetValue = 52 => "ID_FILE_GETVALUE",
    FilePutValue = 53 => "ID_FILE_PUTVALUE",
    FileGetAttribute = 54 => "ID_FILE_GETATTRIBUTE",
    FileGetHelp = 55 => "ID_FILE_GETHELP",
    FileGetName = 56 => "ID_FILE_GETNAME",
    FileGetTag = 57 => "ID_FILE_GETTAG",
    FilePutTag = 58 => "ID_FILE_PUTTAG",
    FileGetId = 59 => "ID_FILE_GETID",
    FilePutId = 60 => "ID_FILE_PUTID",
    FileRelease = 61 => "ID_FILE_RELEASE",
    RobotGetVariable = 62 => "ID_ROBOT_GETVARIABLE",
    RobotGetVariableNames = 63 => "ID_ROBOT_GETVARIABLENAMES",
    RobotExecute = 64 => "ID_ROBOT_EXECUTE",
    RobotAccelerate = 65 => "ID_ROBOT_ACCELERATE",
    RobotChange = 66 => "ID_ROBOT_CHANGE",
    RobotChuck = 67 => "ID_ROBOT_CHUCK",
    RobotDrive = 68 => "ID_ROBOT_DRIVE",
    RobotGoHome = 69 => "ID_ROBOT_GOHOME",
    RobotHalt = 70 => "ID_ROBOT_HALT",
    RobotHold = 71 => "ID_ROBOT_HOLD",
    RobotMove = 72 => "ID_ROBOT_MOVE",
    RobotRotate = 73 => "ID_ROBOT_ROTATE",
    RobotSpeed = 74 => "ID_ROBOT_SPEED",
    RobotUnchuck = 75 => "ID_ROBOT_UNCHUCK",
    RobotUnhold = 76 => "ID_ROBOT_UNHOLD",
    RobotGetAttribute = 77 => "ID_ROBOT_GETATTRIBUTE",
    RobotGetHelp = 78 => "ID_ROBOT_GETHELP",
    RobotGetName = 79 => "ID_ROBOT_GETNAME",
    RobotGetTag = 80 => "ID_ROBOT_GETTAG",
    RobotPutTag = 81 => "ID_ROBOT_PUTTAG",
    RobotGetId = 82 => "ID_ROBOT_GETID",
    RobotPutId = 83 => "ID_ROBOT_PUTID",
    RobotRelease = 84 => "ID_ROBOT_RELEASE",
    TaskGetVariable = 85 => "ID_TASK_GETVARIABLE",
    TaskGetVariableNames = 86 => "ID_TASK_GETVARIABLENAMES",
    TaskExecute = 87 => "ID_TASK_EXECUTE",
    TaskStart = 88 => "ID_TASK_START",
    TaskStop = 89 => "ID_TASK_STOP",
    TaskDelete = 90 => "ID_TASK_DELETE",
    TaskGetFileName = 91 => "ID_TASK_GETFILENAME",
    TaskGetAttribute = 92 => "ID_TASK_GETATTRIBUTE",
    TaskGetHelp = 93 => "ID_TASK_GETHELP",
    TaskGetName = 94 => "ID_TASK_GETNAME",
    TaskGetTag = 95 => "ID_TASK_GETTAG",
    TaskPutTag = 96 => "ID_TASK_PUTTAG",
    TaskGetId = 97 => "ID_TASK_GETID",
    TaskPutId = 98 => "ID_TASK_PUTID",
    TaskRelease = 99 => "ID_TASK_RELEASE",
    VariableGetDateTime = 100 => "ID_VARIABLE_GETDATETIME",
    VariableGetValue = 101 => "ID_VARIABLE_GETVALUE",
    VariablePutValue = 102 => "ID_VARIABLE_PUTVALUE",
    VariableGetAttribute = 103 => "ID_VARIABLE_GETATTRIBUTE",
    VariableGetHelp = 104 => "ID_VARIABLE_GETHELP",
    VariableGetName = 105 => "ID_VARIABLE_GETNAME",
    VariableGetTag = 106 => "ID_VARIABLE_GETTAG",
    VariablePutTag = 107 => "ID_VARIABLE_PUTTAG",
    VariableGetId = 108 => "ID_VARIABLE_GETID",
    VariablePutId = 109 => "ID_VARIABLE_PUTID",
    VariableGetMicrosecond = 110 => "ID_VARIABLE_GETMICROSECOND",
    VariableRelease = 111 => "ID_VARIABLE_RELEASE",
    CommandExecute = 112 => "ID_COMMAND_EXECUTE",
    CommandCancel = 113 => "ID_COMMAND_CANCEL",
    CommandGetTimeout = 114 => "ID_COMMAND_GETTIMEOUT",
    CommandPutTimeout = 115 => "ID_COMMAND_PUTTIMEOUT",
    CommandGetState = 116 => "ID_COMMAND_GETSTATE",
    CommandGetParameters = 117 => "ID_COMMAND_GETPARAMETERS",
    CommandPutParameters = 118 => "ID_COMMAND_PUTPARAMETERS",
    CommandGetResult = 119 => "ID_COMMAND_GETRESULT",
    CommandGetAttribute = 120 => "ID_COMMAND_GETATTRIBUTE",
    CommandGetHelp = 121 => "ID_COMMAND_GETHELP",
    CommandGetName = 122 => "ID_COMMAND_GETNAME",
    CommandGetTag = 123 => "ID_COMMAND_GETTAG",
    CommandPutTag = 124 => "ID_COMMAND_PUTTAG",
    CommandGetId = 125 => "ID_COMMAND_GETID",
    CommandPutId = 126 => "ID_COMMAND_PUTID",
    CommandRelease = 127 => "ID_COMMAND_RELEASE",
    MessageReply = 128 => "ID_MESSAGE_REPLY",
    MessageClear = 129 => "ID_MESSAGE_CLEAR",
    MessageGetDateTime = 130 => "ID_MESSAGE_GETDATETIME",
    MessageGetDescription = 131 => "ID_MESSAGE_GETDESCRIPTION",
    MessageGetDestination = 132 => "ID_MESSAGE_GETDESTINATION",
    MessageGetNumber = 133 => "ID_MESSAGE_GETNUMBER",
    MessageGetSerialNumber = 134 => "ID_MESSAGE_GETSERIALNUMBER",
    MessageGetSource = 135 => "ID_MESSAGE_GETSOURCE",
    MessageGetValue = 136 => "ID_MESSAGE_GETVALUE",
    MessageRelease = 137 => "ID_MESSAGE_RELEASE",
}

impl FuncId {
    /// The id as sent on the wire.
    pub const fn id(self) -> i32 {
        self as i32
    }
}

impl fmt::Display for FuncId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.c_name())
    }
}

/// A request frame: client to server.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Request number, 1..=65535 (0 is never used by clients).
    pub serial: u16,
    /// 0 on TCP; on UDP the serial of this request's first transmission.
    pub reserved: u16,
    /// The function called.
    pub func: FuncId,
    /// The arguments, in the function's order.
    pub args: Vec<Variant>,
}

/// A reply frame: server to client.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The serial of the request this answers.
    pub serial: u16,
    /// Always 0 from Denso's server; kept so frames re-encode byte for byte.
    pub reserved: u16,
    /// The call's result code.
    pub hresult: Hresult,
    /// At most one value ([`super::codec::decode_reply`] enforces it).
    pub args: Vec<Variant>,
}

impl Reply {
    /// The returned value, if the reply carries one.
    pub fn value(&self) -> Option<&Variant> {
        self.args.first()
    }
}

/// Either kind of frame, for code that handles both directions.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// A client's call.
    Request(Request),
    /// A server's answer.
    Reply(Reply),
}

/// Which kind of frame a decoder should expect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Client to server: the `id` field is a [`FuncId`].
    Request,
    /// Server to client: the `id` field is an [`Hresult`].
    Reply,
}
