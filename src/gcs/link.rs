//! Where outgoing frames go and what they are worth to a slow link: the
//! vocabulary shared by the server and its services.

/// A message a service answers with, and where it goes.
pub type Reply = (Dest, super::mav::MavMessage);

/// Index of a link (TCP client, UDP peer, serial port) in the I/O layer.
pub type LinkId = usize;

/// Where an outgoing frame goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    All,
    Link(LinkId),
    AllExcept(LinkId),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    pub dest: Dest,
    pub bytes: Vec<u8>,
    /// What may be dropped first for a link whose queue is filling.
    pub class: Traffic,
}

/// Outgoing traffic by what it is worth to a slow link: replies (ACKs,
/// PARAM_VALUE, the mission protocol, status texts) are kept longest,
/// periodic telemetry goes before them, and frames forwarded for other
/// systems first (a flood from one client must not bury another's replies).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Traffic {
    #[default]
    Reply,
    Telemetry,
    Forwarded,
}
