//! MAVLink links as tokio tasks. Each link parses its bytes into frames
//! and sends them to the core through one channel; the core sends encoded
//! frames back through a bounded per-link queue (a slow client loses
//! telemetry, it never stalls the control loop).

use crate::gcs::frame::{Frame, FrameParser};
use crate::gcs::server::LinkId;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use thiserror::Error;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::mpsc;

/// A link given on the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// TCP server: `tcpin:HOST:PORT`.
    TcpIn(String),
    /// TCP client: `tcp:HOST:PORT` / `tcpout:HOST:PORT`.
    TcpOut(String),
    /// UDP sending to a ground station that listens: `udpout:HOST:PORT` / `udp:HOST:PORT`.
    UdpOut(String),
    /// UDP listening for a ground station: `udpin:HOST:PORT`.
    UdpIn(String),
    /// Serial port (telemetry radio): `serial:DEVICE:BAUD`.
    Serial(String, u32),
}

#[derive(Debug, Error, PartialEq)]
pub enum LinkSpecError {
    #[error("link {0:?}: expected KIND:HOST:PORT with KIND one of tcpin, tcp, tcpout, udpin, udpout, udp, serial")]
    Syntax(String),
    #[error("link {0:?}: bad baud rate")]
    Baud(String),
    #[error("link {arg:?}: unknown option {option:?} after the link (the options are `trusted` and `budget=N`)")]
    UnknownOption { arg: String, option: String },
    #[error("link {0:?}: an option given more than once")]
    RepeatedOption(String),
    #[error("link {arg:?}: `budget={value}`: expected messages per second, a number from {min} to 1000000")]
    Budget {
        arg: String,
        value: String,
        min: f64,
    },
}

impl std::str::FromStr for LinkSpec {
    type Err = LinkSpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| LinkSpecError::Syntax(s.into()))?;
        let addr_ok = |a: &str| {
            a.rsplit_once(':')
                .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok())
        };
        match kind {
            "tcpin" if addr_ok(rest) => Ok(LinkSpec::TcpIn(rest.into())),
            "tcp" | "tcpout" if addr_ok(rest) => Ok(LinkSpec::TcpOut(rest.into())),
            "udpout" | "udp" if addr_ok(rest) => Ok(LinkSpec::UdpOut(rest.into())),
            "udpin" if addr_ok(rest) => Ok(LinkSpec::UdpIn(rest.into())),
            "serial" => {
                let (dev, baud) = match rest.rsplit_once(':') {
                    Some((d, b)) if !d.is_empty() => (
                        d,
                        b.parse::<u32>()
                            .map_err(|_| LinkSpecError::Baud(s.into()))?,
                    ),
                    _ => (rest, 57600),
                };
                if dev.is_empty() {
                    return Err(LinkSpecError::Syntax(s.into()));
                }
                Ok(LinkSpec::Serial(dev.into(), baud))
            }
            _ => Err(LinkSpecError::Syntax(s.into())),
        }
    }
}

impl std::fmt::Display for LinkSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkSpec::TcpIn(a) => write!(f, "tcpin:{a}"),
            LinkSpec::TcpOut(a) => write!(f, "tcp:{a}"),
            LinkSpec::UdpOut(a) => write!(f, "udpout:{a}"),
            LinkSpec::UdpIn(a) => write!(f, "udpin:{a}"),
            LinkSpec::Serial(d, b) => write!(f, "serial:{d}:{b}"),
        }
    }
}

/// What links tell the core.
pub enum LinkEvent {
    Up {
        link: LinkId,
        tx: mpsc::Sender<Arc<Vec<u8>>>,
        name: String,
        /// Exempt from message signing (a wired console), from `--link SPEC,trusted`.
        trusted: bool,
        /// Periodic telemetry per wall second, from `--link SPEC,budget=N`
        /// (`None`: the default budget).
        budget_msgs_per_s: Option<f64>,
    },
    Frames {
        link: LinkId,
        frames: Vec<Frame>,
    },
    Down {
        link: LinkId,
    },
    /// Not from a link: the state writer reports a write, on the same
    /// channel so that the loop wakes for it as for a frame.
    Saved(crate::io::persist::Report),
}

/// Buffers a client may have queued before we drop telemetry for it. The
/// core sends each link one buffer per tick (all its frames of the tick)
/// and one per answer between ticks: at the default streams that is a few
/// buffers a second, so this is minutes of telemetry.
const OUT_QUEUE: usize = 1024;

/// Largest UDP datagram sent: a buffer of frames is split at frame
/// boundaries into datagrams of at most this size, well below the
/// smallest usual path MTU (1,280 bytes for IPv6), so that nothing is
/// fragmented. Ground stations parse several frames per datagram.
pub const MAX_DATAGRAM: usize = 1200;

/// Length of the MAVLink frame at the start of `buf` (v1 or v2, signature
/// included), if it starts with a frame header.
fn frame_len(buf: &[u8]) -> Option<usize> {
    match *buf {
        [0xFD, len, incompat, ..] => {
            Some(12 + usize::from(len) + if incompat & 0x01 != 0 { 13 } else { 0 })
        }
        [0xFE, len, ..] => Some(8 + usize::from(len)),
        _ => None,
    }
}

/// Split a buffer of back-to-back frames into datagrams of at most `max`
/// bytes, at frame boundaries (a single frame longer than `max`, or bytes
/// that are not a frame, go in datagrams of their own, cut at `max`).
pub fn datagrams(buf: &[u8], max: usize) -> Datagrams<'_> {
    Datagrams {
        rest: buf,
        max: max.max(1),
    }
}

/// Iterator of [`datagrams`].
pub struct Datagrams<'a> {
    rest: &'a [u8],
    max: usize,
}

impl<'a> Iterator for Datagrams<'a> {
    type Item = &'a [u8];
    fn next(&mut self) -> Option<&'a [u8]> {
        if self.rest.is_empty() {
            return None;
        }
        let mut end = 0;
        while let Some(n) = self.rest.get(end..).and_then(frame_len) {
            if end + n > self.max || end + n > self.rest.len() {
                break;
            }
            end += n;
        }
        if end == 0 {
            // Not a frame, or one larger than a datagram: cut it.
            end = self.rest.len().min(self.max);
        }
        let (d, rest) = self.rest.split_at(end);
        self.rest = rest;
        Some(d)
    }
}

static NEXT_LINK: AtomicUsize = AtomicUsize::new(0);

fn next_link_id() -> LinkId {
    NEXT_LINK.fetch_add(1, Ordering::Relaxed)
}

/// A `--link` argument: a spec, optionally followed by `,trusted` and
/// `,budget=N` (periodic telemetry per wall second, for a slow radio).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkArg {
    pub spec: LinkSpec,
    pub trusted: bool,
    pub budget_msgs_per_s: Option<f64>,
}

impl std::str::FromStr for LinkArg {
    type Err = LinkSpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        // The options after the first comma are checked first, so that an
        // error names the part that is wrong, not the link before it.
        let (spec, options) = match s.split_once(',') {
            Some((spec, options)) => (spec, options.split(',').collect::<Vec<_>>()),
            None => (s, Vec::new()),
        };
        let mut trusted = false;
        let mut budget_msgs_per_s = None;
        for option in options {
            match option.trim() {
                "trusted" if trusted => return Err(LinkSpecError::RepeatedOption(s.into())),
                "trusted" => trusted = true,
                b if b.starts_with("budget=") => {
                    if budget_msgs_per_s.is_some() {
                        return Err(LinkSpecError::RepeatedOption(s.into()));
                    }
                    let value = &b["budget=".len()..];
                    let min = crate::gcs::budget::MIN_BUDGET_MSGS_PER_S;
                    match value.parse::<f64>() {
                        Ok(x) if (min..=1e6).contains(&x) => budget_msgs_per_s = Some(x),
                        _ => {
                            return Err(LinkSpecError::Budget {
                                arg: s.into(),
                                value: value.into(),
                                min,
                            })
                        }
                    }
                }
                other => {
                    return Err(LinkSpecError::UnknownOption {
                        arg: s.into(),
                        option: other.into(),
                    })
                }
            }
        }
        Ok(LinkArg {
            spec: spec.parse()?,
            trusted,
            budget_msgs_per_s,
        })
    }
}

impl std::fmt::Display for LinkArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}{}",
            self.spec,
            if self.trusted { ",trusted" } else { "" }
        )?;
        if let Some(b) = self.budget_msgs_per_s {
            write!(f, ",budget={b}")?;
        }
        Ok(())
    }
}

impl From<LinkSpec> for LinkArg {
    fn from(spec: LinkSpec) -> Self {
        LinkArg {
            spec,
            trusted: false,
            budget_msgs_per_s: None,
        }
    }
}

/// Start a link from a `--link` argument: a trusted link's events are
/// marked so on their way to the core, and a link with a budget carries it.
pub async fn start_arg(arg: &LinkArg, events: mpsc::Sender<LinkEvent>) -> std::io::Result<()> {
    if !arg.trusted && arg.budget_msgs_per_s.is_none() {
        return start(&arg.spec, events).await;
    }
    let (tx, mut rx) = mpsc::channel::<LinkEvent>(256);
    start(&arg.spec, tx).await?;
    let (is_trusted, budget) = (arg.trusted, arg.budget_msgs_per_s);
    tokio::spawn(async move {
        while let Some(mut e) = rx.recv().await {
            if let LinkEvent::Up {
                trusted,
                budget_msgs_per_s,
                ..
            } = &mut e
            {
                *trusted |= is_trusted;
                *budget_msgs_per_s = budget;
            }
            if events.send(e).await.is_err() {
                break;
            }
        }
    });
    Ok(())
}

/// Start a link; errors binding/opening are returned at once.
pub async fn start(spec: &LinkSpec, events: mpsc::Sender<LinkEvent>) -> std::io::Result<()> {
    match spec {
        LinkSpec::TcpIn(addr) => {
            let listener = TcpListener::bind(addr).await?;
            tokio::spawn(tcp_accept_loop(listener, events));
        }
        LinkSpec::TcpOut(addr) => {
            let addr = addr.clone();
            tokio::spawn(async move {
                // Keep reconnecting: a ground station may come and go.
                loop {
                    if let Ok(stream) = TcpStream::connect(&addr).await {
                        let _ = stream.set_nodelay(true);
                        serve_tcp(stream, format!("tcp:{addr}"), events.clone()).await;
                    }
                    if events.is_closed() {
                        break;
                    }
                    tokio::time::sleep(std::time::Duration::from_secs(1)).await;
                }
            });
        }
        LinkSpec::UdpOut(addr) => {
            let target: SocketAddr = tokio::net::lookup_host(addr.as_str())
                .await?
                .next()
                .ok_or_else(|| {
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        format!("cannot resolve {addr}"),
                    )
                })?;
            let bind: SocketAddr = if target.is_ipv4() {
                "0.0.0.0:0"
            } else {
                "[::]:0"
            }
            .parse()
            .map_err(std::io::Error::other)?;
            let sock = UdpSocket::bind(bind).await?;
            tokio::spawn(serve_udp(
                sock,
                Some(target),
                format!("udpout:{addr}"),
                events,
            ));
        }
        LinkSpec::UdpIn(addr) => {
            let sock = UdpSocket::bind(addr.as_str()).await?;
            tokio::spawn(serve_udp(sock, None, format!("udpin:{addr}"), events));
        }
        LinkSpec::Serial(dev, baud) => {
            let port = serialport::new(dev.as_str(), *baud)
                .timeout(std::time::Duration::from_millis(50))
                .open()
                .map_err(std::io::Error::other)?;
            serve_serial(port, format!("serial:{dev}:{baud}"), events);
        }
    }
    Ok(())
}

async fn tcp_accept_loop(listener: TcpListener, events: mpsc::Sender<LinkEvent>) {
    loop {
        match listener.accept().await {
            Ok((stream, peer)) => {
                let _ = stream.set_nodelay(true);
                let ev = events.clone();
                tokio::spawn(
                    async move { serve_tcp(stream, format!("tcp client {peer}"), ev).await },
                );
            }
            Err(e) => {
                tracing::warn!("accept failed: {e}");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            }
        }
        if events.is_closed() {
            break;
        }
    }
}

async fn serve_tcp(stream: TcpStream, name: String, events: mpsc::Sender<LinkEvent>) {
    let link = next_link_id();
    let (tx, mut rx) = mpsc::channel::<Arc<Vec<u8>>>(OUT_QUEUE);
    if events
        .send(LinkEvent::Up {
            link,
            tx,
            name: name.clone(),
            trusted: false,
            budget_msgs_per_s: None,
        })
        .await
        .is_err()
    {
        return;
    }
    tracing::info!("link {link} up: {name}");
    let (mut rd, mut wr) = stream.into_split();
    let writer = tokio::spawn(async move {
        while let Some(bytes) = rx.recv().await {
            if wr.write_all(&bytes).await.is_err() {
                break;
            }
        }
    });
    let mut parser = FrameParser::new();
    let mut buf = vec![0u8; 4096];
    loop {
        match rd.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                let mut frames = Vec::new();
                parser.push(&buf[..n], &mut frames);
                if !frames.is_empty()
                    && events
                        .send(LinkEvent::Frames { link, frames })
                        .await
                        .is_err()
                {
                    break;
                }
            }
        }
    }
    writer.abort();
    let _ = events.send(LinkEvent::Down { link }).await;
    tracing::info!("link {link} down: {name}");
}

async fn serve_udp(
    sock: UdpSocket,
    target: Option<SocketAddr>,
    name: String,
    events: mpsc::Sender<LinkEvent>,
) {
    let link = next_link_id();
    let (tx, mut rx) = mpsc::channel::<Arc<Vec<u8>>>(OUT_QUEUE);
    if events
        .send(LinkEvent::Up {
            link,
            tx,
            name: name.clone(),
            trusted: false,
            budget_msgs_per_s: None,
        })
        .await
        .is_err()
    {
        return;
    }
    tracing::info!("link {link} up: {name}");
    let sock = Arc::new(sock);
    // Replies go to whoever spoke to us last (as ArduPilot does), else to the target.
    let peer = Arc::new(std::sync::Mutex::new(target));
    let (s2, p2) = (sock.clone(), peer.clone());
    tokio::spawn(async move {
        while let Some(bytes) = rx.recv().await {
            let dest = p2.lock().ok().and_then(|g| *g);
            if let Some(d) = dest {
                for datagram in datagrams(&bytes, MAX_DATAGRAM) {
                    // A ground station that is not listening yet is not an error.
                    let _ = s2.send_to(datagram, d).await;
                }
            }
        }
    });
    let mut parser = FrameParser::new();
    let mut buf = vec![0u8; 65536];
    loop {
        match sock.recv_from(&mut buf).await {
            Ok((n, from)) => {
                if let Ok(mut g) = peer.lock() {
                    *g = Some(from);
                }
                let mut frames = Vec::new();
                parser.push(&buf[..n], &mut frames);
                if !frames.is_empty()
                    && events
                        .send(LinkEvent::Frames { link, frames })
                        .await
                        .is_err()
                {
                    break;
                }
            }
            Err(e) => {
                // ICMP port-unreachable from an absent listener shows up here; carry on.
                tracing::trace!("udp {name}: {e}");
                tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                if events.is_closed() {
                    break;
                }
            }
        }
    }
}

fn serve_serial(
    port: Box<dyn serialport::SerialPort>,
    name: String,
    events: mpsc::Sender<LinkEvent>,
) {
    let link = next_link_id();
    let (tx, mut rx) = mpsc::channel::<Arc<Vec<u8>>>(OUT_QUEUE);
    let mut writer = match port.try_clone() {
        Ok(w) => w,
        Err(e) => {
            tracing::error!("{name}: cannot clone port: {e}");
            return;
        }
    };
    let mut reader = port;
    let ev = events.clone();
    let n2 = name.clone();
    std::thread::spawn(move || {
        if ev
            .blocking_send(LinkEvent::Up {
                link,
                tx,
                name: n2.clone(),
                trusted: false,
                budget_msgs_per_s: None,
            })
            .is_err()
        {
            return;
        }
        let mut parser = FrameParser::new();
        let mut buf = [0u8; 1024];
        loop {
            match reader.read(&mut buf) {
                Ok(0) => continue,
                Ok(n) => {
                    let mut frames = Vec::new();
                    parser.push(&buf[..n], &mut frames);
                    if !frames.is_empty()
                        && ev
                            .blocking_send(LinkEvent::Frames { link, frames })
                            .is_err()
                    {
                        break;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
                Err(e) => {
                    tracing::warn!("{n2}: {e}");
                    break;
                }
            }
        }
        let _ = ev.blocking_send(LinkEvent::Down { link });
    });
    std::thread::spawn(move || {
        while let Some(bytes) = rx.blocking_recv() {
            if writer.write_all(&bytes).is_err() {
                break;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_link_specs() {
        assert_eq!(
            "tcpin:0.0.0.0:5760".parse(),
            Ok(LinkSpec::TcpIn("0.0.0.0:5760".into()))
        );
        assert_eq!(
            "udpout:127.0.0.1:14550".parse(),
            Ok(LinkSpec::UdpOut("127.0.0.1:14550".into()))
        );
        assert_eq!(
            "serial:/dev/ttyAMA0:57600".parse(),
            Ok(LinkSpec::Serial("/dev/ttyAMA0".into(), 57600))
        );
        assert!("bogus:1:2".parse::<LinkSpec>().is_err());
        assert!("tcpin:nohost".parse::<LinkSpec>().is_err());
        assert!("serial:/dev/x:fast".parse::<LinkSpec>().is_err());
    }

    #[test]
    fn a_link_arguments_error_names_the_part_that_is_wrong() {
        assert_eq!(
            "tcpin:127.0.0.1:5760,trusted".parse(),
            Ok(LinkArg {
                spec: LinkSpec::TcpIn("127.0.0.1:5760".into()),
                trusted: true,
                budget_msgs_per_s: None,
            })
        );
        let radio: LinkArg = "serial:/dev/ttyAMA0:57600,budget=140".parse().unwrap();
        assert_eq!(radio.budget_msgs_per_s, Some(140.0));
        assert_eq!(radio.to_string(), "serial:/dev/ttyAMA0:57600,budget=140");
        for bad in [
            "budget=0",
            "budget=fast",
            "budget=nan",
            "budget=1e9",
            "budget=",
        ] {
            let arg = format!("udpout:127.0.0.1:14550,{bad}");
            let e = arg.parse::<LinkArg>().unwrap_err();
            assert!(matches!(e, LinkSpecError::Budget { .. }), "{bad}: {e}");
            assert!(e.to_string().contains("messages per second"), "{e}");
        }
        let twice = "udpout:127.0.0.1:14550,budget=5,budget=6";
        assert!(matches!(
            twice.parse::<LinkArg>(),
            Err(LinkSpecError::RepeatedOption(_))
        ));
        let twice = "tcpin:127.0.0.1:5760,trusted,trusted";
        assert_eq!(
            twice.parse::<LinkArg>(),
            Err(LinkSpecError::RepeatedOption(twice.into()))
        );
        let e = twice.parse::<LinkArg>().unwrap_err().to_string();
        assert!(e.contains("given more than once"), "{e}");
        assert!(!e.contains("KIND:HOST:PORT"), "{e}");
        let e = "serial:/dev/ttyAMA0:57600,trusted,trusted"
            .parse::<LinkArg>()
            .unwrap_err();
        assert!(matches!(e, LinkSpecError::RepeatedOption(_)), "{e}");
        let e = "udpout:127.0.0.1:14550,trustd"
            .parse::<LinkArg>()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "link \"udpout:127.0.0.1:14550,trustd\": unknown option \"trustd\" after the link (the options are `trusted` and `budget=N`)"
        );
        // A bad link with a good option still names the link.
        assert!(matches!(
            "tcpin:nohost,trusted".parse::<LinkArg>(),
            Err(LinkSpecError::Syntax(s)) if s == "tcpin:nohost"
        ));
    }

    /// A v2 frame with `len` payload bytes (signed: with a signature).
    fn v2(len: u8, signed: bool, fill: u8) -> Vec<u8> {
        let mut f = vec![0xFD, len, u8::from(signed), 0, 0, 1, 1, 0, 0, 0];
        f.extend(std::iter::repeat_n(fill, usize::from(len) + 2));
        if signed {
            f.extend([fill; 13]);
        }
        f
    }

    #[test]
    fn datagrams_split_at_frame_boundaries() {
        assert_eq!(frame_len(&v2(9, false, 0)), Some(21));
        assert_eq!(frame_len(&v2(9, true, 0)), Some(34));
        assert_eq!(frame_len(&[0xFE, 9, 0]), Some(17));
        assert_eq!(frame_len(&[0x00, 9]), None);
        assert_eq!(frame_len(&[0xFD]), None);
        // 10 frames of 267 bytes (255-byte payloads): 4 per 1,200-byte datagram.
        let mut buf = Vec::new();
        let mut frames = Vec::new();
        for k in 0..10u8 {
            let f = v2(255, k % 3 == 0, k);
            buf.extend_from_slice(&f);
            frames.push(f);
        }
        let parts: Vec<&[u8]> = datagrams(&buf, MAX_DATAGRAM).collect();
        assert_eq!(parts.concat(), buf);
        assert!(parts.iter().all(|d| d.len() <= MAX_DATAGRAM));
        assert!(parts.len() >= 3 && parts.len() <= 4, "{}", parts.len());
        // Every datagram holds whole frames.
        let mut at = 0;
        for d in &parts {
            let mut off = 0;
            while off < d.len() {
                let n = frame_len(&d[off..]).unwrap();
                assert_eq!(&d[off..off + n], frames[at].as_slice());
                off += n;
                at += 1;
            }
            assert_eq!(off, d.len());
        }
        assert_eq!(at, frames.len());
        // Small buffers go in one datagram; empty ones in none.
        let small = [v2(9, false, 1), v2(28, false, 2)].concat();
        assert_eq!(datagrams(&small, MAX_DATAGRAM).count(), 1);
        assert_eq!(datagrams(&[], MAX_DATAGRAM).count(), 0);
        // Bytes that are not frames, or a truncated frame, are still sent, cut at the size.
        let junk = vec![0x55u8; 3000];
        let parts: Vec<&[u8]> = datagrams(&junk, MAX_DATAGRAM).collect();
        assert_eq!(
            parts.iter().map(|d| d.len()).collect::<Vec<_>>(),
            [1200, 1200, 600]
        );
        let cut = &small[..small.len() - 3];
        let parts: Vec<&[u8]> = datagrams(cut, MAX_DATAGRAM).collect();
        assert_eq!(parts.concat(), cut);
        assert_eq!(parts[0].len(), 21);
    }
}
