//! The AcoustoBots board over UDP: wire frames as datagrams to the board's address (port 54007
//! by default), never faster than the board takes them. Frames are paced at the end of each base
//! step ([`BoardLink::flush`]): the newest frame goes out if a board period has passed since the
//! last one sent, else it waits for the next flush and the ones in between are held back.
//! The board is switched off (amplitudes 0) when the link is told to, and when it is dropped
//! without having been (a panic, an early return).

use crate::link::{BoardLink, LinkError};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// The board firmware's UDP port.
pub const BOARD_PORT: u16 = 54007;
/// The off frame goes out this many times, a board period apart (UDP over Wi-Fi loses some).
const OFF_REPEATS: usize = 3;

pub struct UdpLink {
    socket: UdpSocket,
    addr: SocketAddr,
    period: Duration,
    last: Option<Instant>,
    off: Vec<u8>,
    switched_off: bool,
    /// The newest frame not yet sent (a newer one replaces it).
    pending: Option<Vec<u8>>,
}

impl UdpLink {
    /// A link to `addr` taking at most `max_rate_hz` frames a second; `off` is the board's off
    /// frame ([`crate::frame::off_frame`]). Binds an ephemeral port on the matching side
    /// (loopback for a loopback board).
    pub fn new(addr: SocketAddr, max_rate_hz: f64, off: Vec<u8>) -> Result<Self, LinkError> {
        let period = Duration::try_from_secs_f64(1.0 / max_rate_hz)
            .ok()
            .filter(|_| max_rate_hz.is_finite() && max_rate_hz > 0.0)
            .ok_or_else(|| {
                LinkError::Down(format!(
                    "board rate must be positive and finite, got {max_rate_hz} Hz"
                ))
            })?;
        let local: SocketAddr = if addr.ip().is_loopback() {
            ([127, 0, 0, 1], 0).into()
        } else if addr.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let down = |e: std::io::Error| LinkError::Down(format!("board at {addr}: {e}"));
        let socket = UdpSocket::bind(local).map_err(down)?;
        socket.connect(addr).map_err(down)?;
        Ok(Self {
            socket,
            addr,
            period,
            last: None,
            off,
            switched_off: false,
            pending: None,
        })
    }

    fn transmit(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        self.last = Some(Instant::now());
        self.socket
            .send(frame)
            .map(|_| ())
            .map_err(|e| LinkError::Down(format!("board at {}: {e}", self.addr)))
    }

    /// Whether something answers at the board's address: sends the off frame (harmless) and
    /// waits `wait` for the refusal a closed port sends back. Ok(true): nothing refused it.
    pub fn probe(&mut self, wait: Duration) -> Result<bool, LinkError> {
        let off = self.off.clone();
        self.transmit(&off)?;
        let _ = self.socket.set_read_timeout(Some(wait));
        let mut buf = [0u8; 512];
        let answer = self.socket.recv(&mut buf);
        let _ = self.socket.set_read_timeout(None);
        match answer {
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(false),
            _ => Ok(true),
        }
    }
}

impl BoardLink for UdpLink {
    fn send(&mut self, _t: f64, frame: &[u8]) -> Result<(), LinkError> {
        self.pending = Some(frame.to_vec());
        Ok(())
    }

    fn flush(&mut self) -> Result<(), LinkError> {
        if self.last.is_some_and(|l| l.elapsed() < self.period) {
            return Ok(());
        }
        let Some(frame) = self.pending.take() else {
            return Ok(());
        };
        self.switched_off = false;
        self.transmit(&frame)
    }

    fn switch_off(&mut self) -> Result<(), LinkError> {
        self.pending = None;
        let off = self.off.clone();
        let mut result = Ok(());
        for _ in 0..OFF_REPEATS {
            if let Some(wait) = self.last.map(|l| self.period.saturating_sub(l.elapsed())) {
                std::thread::sleep(wait);
            }
            result = result.and(self.transmit(&off));
        }
        self.switched_off = true;
        result
    }
}

impl Drop for UdpLink {
    fn drop(&mut self) {
        if !self.switched_off {
            let _ = self.switch_off();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::Board;

    #[test]
    fn frames_are_rate_limited_and_the_board_is_left_off() {
        let board = Board::acoustobots_8x8();
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let off = crate::frame::off_frame(&board).unwrap();
        assert_eq!(off.len(), 128);
        assert_eq!(off[0], 128, "start flag on byte 0");
        assert!(off[64..].iter().all(|&a| a == 0));
        let mut link = UdpLink::new(rx.local_addr().unwrap(), 100.0, off.clone()).unwrap();
        let mut frame = vec![1u8; 128];
        frame[0] = 129;
        let start = Instant::now();
        // 50 steps of ~1 ms, each offering a burst of frames, at 100/s: about 5 go out, each
        // the newest of its burst.
        for _ in 0..50 {
            link.send(0.0, &[0u8; 128]).unwrap();
            link.send(0.0, &frame).unwrap();
            link.flush().unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        let offered = start.elapsed().as_secs_f64();
        drop(link);
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        while let Ok(n) = rx.recv(&mut buf) {
            got.push(buf[..n].to_vec());
            if got.last() == Some(&off) && got.iter().filter(|f| **f == off).count() == OFF_REPEATS
            {
                break;
            }
        }
        let frames = got.iter().filter(|f| **f == frame).count();
        assert!(
            got.iter().all(|f| *f == frame || *f == off),
            "only the newest of a burst goes out"
        );
        assert!(
            frames >= 1 && frames as f64 <= offered * 100.0 + 1.0,
            "{frames} in {offered} s"
        );
        assert_eq!(
            got.last(),
            Some(&off),
            "dropping the link switched the board off"
        );
    }

    #[test]
    fn a_rate_that_makes_no_period_is_refused() {
        let addr: SocketAddr = "127.0.0.1:9".parse().unwrap();
        for rate in [0.0, -1.0, f64::NAN, 1e-300] {
            assert!(UdpLink::new(addr, rate, vec![128]).is_err(), "{rate}");
        }
    }

    #[test]
    fn a_closed_port_is_found_by_the_probe() {
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = probe.local_addr().unwrap();
        drop(probe);
        let off = crate::frame::off_frame(&Board::acoustobots_8x8()).unwrap();
        let mut link = UdpLink::new(addr, 1300.0, off).unwrap();
        assert!(!link.probe(Duration::from_millis(300)).unwrap());
    }
}
