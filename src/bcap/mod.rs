//! b-CAP: Denso's binary protocol to RC8 controllers, std only.
//!
//! Layers, from the wire up:
//!
//! - Data types: [`Variant`] (type codes in [`vt`]), [`Request`], [`Reply`],
//!   [`FuncId`], [`Hresult`].
//! - [`codec`]: sans-IO encode/decode with hard caps on frame and array
//!   sizes.
//! - [`Client`]: blocking b-CAP client over TCP or UDP (UDP with Denso's
//!   retry/serial rules), typed calls and a generic [`Client::call`].
//! - [`SlaveSession`]: the slave-mode streaming loop (API in \[rad\], wire in
//!   \[deg\]) in 0x202, 0x102 or mode 0 ([`SlaveMode`]), with joint
//!   position and step checks before anything is sent, explicit send and
//!   receive formats, a bounded clean-up and optional recovery; it
//!   allocates nothing per command.
//! - `sim` (feature `bcap-sim`): a simulated RC8 + VS050 for tests and
//!   examples: a sans-IO controller (`sim::Controller`, fake-clock
//!   testable) behind a TCP/UDP transport (`sim::SimController`).
//!
//! Errors come in two layers: [`LinkError`] (I/O, timeouts, malformed frames)
//! and [`BcapError::Controller`] (a controller's HRESULT, with the function
//! that failed). Facts about the protocol come from
//! `shared/reference/bcap-protocol.md`; where that reference marks a fact
//! as uncertain, the choice made here is documented at the item.
//!
//! ```
//! # #[cfg(feature = "bcap-sim")]
//! use hqp::bcap::sim::{SimController, SimSettings};
//! use hqp::bcap::{
//!     Client, ClientSettings, ControllerSettings, SessionSettings, SlaveMode, SlaveSession,
//! };
//!
//! # #[cfg(not(feature = "bcap-sim"))] fn main() {}
//! # #[cfg(feature = "bcap-sim")]
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let sim = SimController::start("127.0.0.1:0".parse()?, SimSettings::default())?;
//! let mut client = Client::connect_udp(sim.udp_addr(), ClientSettings::default())?;
//! // Service_Start, Controller_Connect ("CaoProv.DENSO.VRC"), GetRobot "Arm".
//! let (ctrl, robot) = client.open(&ControllerSettings::default())?;
//! let settings = SessionSettings::vs050(SlaveMode::SyncWait);
//! let mut session = SlaveSession::start(&mut client, robot, settings)?;
//! let mut q = session.measured().to_vec(); // \[rad\]
//! q[0] += 0.01; // within 3.93 rad/s × 8 ms
//! let measured = session.command(&q)?; // \[rad\], one controller cycle later
//! assert!((measured[0] - q[0]).abs() < 1e-9);
//! session.finish()?; // slvChangeMode 0, GiveArm, within 1 s
//! client.close_objects(ctrl, robot)?; // Release, Disconnect, Service_Stop
//! # Ok(())
//! # }
//! ```

mod client;
pub mod codec;
mod error;
mod message;
pub mod pose;
mod session;
#[cfg(feature = "bcap-sim")]
pub mod sim;
mod variant;

pub use client::{
    Client, ClientSettings, ControllerHandle, ControllerSettings, DEFAULT_PROVIDER, RobotHandle,
    Transport, VariableHandle,
};
pub use error::{BcapError, DecodeError, EncodeError, LinkError, Operation, SessionError};
pub use message::{Direction, FuncId, Hresult, Message, Reply, Request};
pub use session::{
    ArmLimits, J_POSE_LEN, PoseType, RECV_FORMAT_EXTRAS, Recovery, SessionSettings, SessionStats,
    SlaveMode, SlaveSession,
};
pub use variant::{Variant, vt};
