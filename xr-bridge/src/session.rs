//! One client's session: the snapshot on connect, then updates under per-client flow control.
//!
//! - State (poses, glyphs, telemetry), clouds and camera frames are latest-wins: a session sends
//!   the newest value when its rate allows, never a backlog.
//! - Authority events and notices are sent in order from a bounded buffer; a client that falls
//!   [`EVENT_BUFFER`](crate::hub::EVENT_BUFFER) behind is told how many it missed.
//! - A client whose cloud sends take more than half its cloud period is degraded: its point
//!   budget halves (down to [`SessionLimits::min_point_budget`]), then its rate; it recovers
//!   stepwise once sends are fast again. Each change is announced with a `Degraded` message.
//! - A send that cannot complete within [`SessionLimits::send_timeout`] (a client that stopped
//!   reading) closes the connection. Sessions share nothing mutable, so one slow client never
//!   slows another, the hub or zenoh.
//! - Client frames are decoded strictly; a malformed one closes the connection with its reason.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, WebSocket};
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use spirit_core::net::wall_clock_ns;
use tokio::sync::{broadcast, mpsc, watch};
use tokio::time::Instant;

use crate::hub::{Channels, Frame, frame};
use crate::protocol::{
    ClientMessage, Degraded, Hello, Notice, NoticeLevel, ServerMessage, decode_client,
};

/// How long a new session waits for the client's hello before sending its own.
const HELLO_WAIT: Duration = Duration::from_millis(500);

/// What the bridge allows every client at most, and how it degrades them.
#[derive(Debug, Clone)]
pub struct SessionLimits {
    /// Points per cloud at most.
    pub max_point_budget: u32,
    /// Cloud rate at most (Hz).
    pub max_cloud_rate_hz: f32,
    /// Camera rate at most (Hz).
    pub max_camera_rate_hz: f32,
    /// Poses, glyphs and telemetry at most this often (Hz).
    pub state_rate_hz: f32,
    /// Degradation never goes below this budget.
    pub min_point_budget: u32,
    /// … nor below this cloud rate (Hz).
    pub min_cloud_rate_hz: f32,
    /// A send blocked this long closes the connection.
    pub send_timeout: Duration,
    /// Each client's bandwidth cap (bit/s over any 1 s window, every message counted at the
    /// socket; `--max-mbps`). Clouds are sized to fit it and one that would overrun it is
    /// skipped (a newer one follows).
    pub max_bits_per_s: f64,
}

/// The default per-client cap (`--max-mbps 40`): four headsets fit a good access point.
pub const DEFAULT_MAX_MBPS: f64 = 40.0;

/// Bytes on the wire per point of the current cloud coding (quantised position + RGB565).
const CLOUD_BYTES_PER_POINT: f64 = 8.0;

/// A session's bytes sent over the last second: the cap's account and the achieved rate.
#[derive(Debug, Default)]
struct RateWindow {
    sent: std::collections::VecDeque<(Instant, usize)>,
    total: usize,
}

impl RateWindow {
    const WINDOW: Duration = Duration::from_secs(1);

    fn expire(&mut self, now: Instant) {
        while let Some(&(t, n)) = self.sent.front() {
            if now.duration_since(t) < Self::WINDOW {
                break;
            }
            self.total -= n;
            self.sent.pop_front();
        }
    }

    fn record(&mut self, now: Instant, bytes: usize) {
        self.expire(now);
        self.sent.push_back((now, bytes));
        self.total += bytes;
    }

    /// Whether `bytes` more fit under `cap_bits_per_s` over the window ending now.
    fn fits(&mut self, now: Instant, bytes: usize, cap_bits_per_s: f64) -> bool {
        self.expire(now);
        ((self.total + bytes) as f64) * 8.0 <= cap_bits_per_s
    }

    /// Bits per second over the last window.
    fn bits_per_s(&mut self, now: Instant) -> f64 {
        self.expire(now);
        self.total as f64 * 8.0
    }
}

impl Default for SessionLimits {
    fn default() -> Self {
        Self {
            max_point_budget: 100_000,
            max_cloud_rate_hz: 30.0,
            max_camera_rate_hz: 10.0,
            state_rate_hz: 60.0,
            min_point_budget: 2_000,
            min_cloud_rate_hz: 2.0,
            send_timeout: Duration::from_secs(5),
            max_bits_per_s: DEFAULT_MAX_MBPS * 1e6,
        }
    }
}

/// Counters over all sessions (for `/status` and the benchmark).
#[derive(Debug, Default)]
pub struct SessionStats {
    /// Sessions opened.
    pub opened: AtomicU64,
    /// Sessions now open.
    pub open: AtomicU64,
    /// Messages sent.
    pub messages: AtomicU64,
    /// Bytes sent (WebSocket payloads).
    pub bytes: AtomicU64,
    /// Clouds sent.
    pub clouds: AtomicU64,
    /// Points sent.
    pub points: AtomicU64,
    /// Degradations (budget or rate lowered).
    pub degraded: AtomicU64,
    /// Sessions closed because a send timed out.
    pub stalled: AtomicU64,
    /// Sessions closed because of a malformed client frame.
    pub refused_frames: AtomicU64,
    /// View messages (head poses) received.
    pub views: AtomicU64,
    /// Sessions closed because their token was revoked.
    pub revoked: AtomicU64,
    /// Clouds skipped because they would have overrun the client's bandwidth cap.
    pub clouds_over_cap: AtomicU64,
    /// The highest rate any session reached over a 1 s window (bit/s, at the socket).
    pub max_session_bits_per_s: AtomicU64,
    /// The newest head pose any client sent (`world_from_head`; for the status page and tests —
    /// view-dependent decimation is not built yet).
    pub last_view: std::sync::Mutex<Option<nalgebra::Isometry3<f64>>>,
}

/// What the client asked for (its hello), capped by the limits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Requested {
    point_budget: u32,
    cloud_rate_hz: f32,
    camera_rate_hz: f32,
}

/// Why the session ends, and the close frame to send if the socket still takes one.
#[derive(Debug, Clone)]
struct Close {
    code: u16,
    reason: String,
}

/// Runs one client until it leaves, misbehaves or stalls.
pub async fn run(
    socket: WebSocket,
    peer: String,
    channels: Arc<Channels>,
    limits: SessionLimits,
    stats: Arc<SessionStats>,
    (tokens, token): (crate::token::TokenSet, crate::token::Token),
) {
    stats.opened.fetch_add(1, Ordering::Relaxed);
    // Counted open until this future is dropped, however it ends (a panic in the session's
    // task included): a leaked count would lock every later client out at the session limit.
    let _open = OpenSession::new(Arc::clone(&stats));
    let (sink, stream) = socket.split();
    let initial = Requested {
        point_budget: limits.max_point_budget,
        cloud_rate_hz: limits.max_cloud_rate_hz,
        camera_rate_hz: limits.max_camera_rate_hz.min(5.0),
    };
    let (settings_tx, settings_rx) = watch::channel(initial);
    let (close_tx, close_rx) = mpsc::channel(1);
    // A reload that no longer holds this session's token closes it.
    let revocation = {
        let (close, stats, mut changes) = (close_tx.clone(), Arc::clone(&stats), tokens.changes());
        tokio::spawn(async move {
            while changes.changed().await.is_ok() {
                if !tokens.holds(&token) {
                    stats.revoked.fetch_add(1, Ordering::Relaxed);
                    let _ = close
                        .send(Close {
                            code: 1008,
                            reason: "token revoked".into(),
                        })
                        .await;
                    break;
                }
            }
        })
    };
    let reader = tokio::spawn(read_loop(
        stream,
        peer.clone(),
        limits.clone(),
        settings_tx,
        close_tx,
        Arc::clone(&stats),
    ));
    let outcome = Writer {
        sink,
        channels,
        limits,
        stats: Arc::clone(&stats),
        requested: initial,
        window: RateWindow::default(),
    }
    .run(settings_rx, close_rx)
    .await;
    reader.abort();
    revocation.abort();
    match outcome {
        Ok(reason) => tracing::info!(%peer, %reason, "client session ended"),
        Err(reason) => tracing::warn!(%peer, %reason, "client session closed"),
    }
}

/// One open session in [`SessionStats::open`], from `new` to drop.
struct OpenSession(Arc<SessionStats>);

impl OpenSession {
    fn new(stats: Arc<SessionStats>) -> Self {
        stats.open.fetch_add(1, Ordering::Relaxed);
        Self(stats)
    }
}

impl Drop for OpenSession {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn read_loop(
    mut stream: SplitStream<WebSocket>,
    peer: String,
    limits: SessionLimits,
    settings: watch::Sender<Requested>,
    close: mpsc::Sender<Close>,
    stats: Arc<SessionStats>,
) {
    let refuse = |code: u16, reason: String| {
        stats.refused_frames.fetch_add(1, Ordering::Relaxed);
        Close { code, reason }
    };
    let end = loop {
        let message = match stream.next().await {
            None => {
                break Close {
                    code: 1000,
                    reason: "client closed".into(),
                };
            }
            Some(Err(e)) => {
                let text = e.to_string();
                let code = if text.contains("too long") || text.contains("too big") {
                    1009
                } else {
                    1002
                };
                break refuse(code, format!("bad WebSocket frame: {text}"));
            }
            Some(Ok(m)) => m,
        };
        match message {
            Message::Binary(bytes) => match decode_client(&bytes) {
                Ok((
                    _,
                    ClientMessage::Hello {
                        point_budget,
                        max_cloud_rate_hz,
                        camera_rate_hz,
                        name,
                    },
                )) => {
                    tracing::info!(%peer, client = %name, point_budget, max_cloud_rate_hz, "client hello");
                    settings.send_replace(Requested {
                        point_budget: point_budget.min(limits.max_point_budget),
                        cloud_rate_hz: max_cloud_rate_hz.min(limits.max_cloud_rate_hz),
                        camera_rate_hz: camera_rate_hz.min(limits.max_camera_rate_hz),
                    });
                }
                Ok((_, ClientMessage::View { world_from_head })) => {
                    // A head pose is for the supervisor's view and never reaches the robot side.
                    stats.views.fetch_add(1, Ordering::Relaxed);
                    *stats
                        .last_view
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(world_from_head);
                }
                Ok((_, ClientMessage::Gesture { .. } | ClientMessage::Ack { .. })) => {
                    // View and gesture state and acks are accepted and validated; they are for
                    // the client's own UI and future view-dependent decimation and never reach
                    // the robot side.
                }
                Err(e) => {
                    let code = if matches!(e, crate::protocol::DecodeError::TooLarge { .. }) {
                        1009
                    } else {
                        1007
                    };
                    break refuse(code, format!("malformed client frame: {e}"));
                }
            },
            Message::Text(_) => {
                break refuse(1003, "text frames are not part of the XR protocol".into());
            }
            Message::Close(_) => {
                break Close {
                    code: 1000,
                    reason: "client closed".into(),
                };
            }
            Message::Ping(_) | Message::Pong(_) => {}
        }
    };
    let _ = close.send(end).await;
}

/// A stream with a minimum interval between sends.
struct Pace {
    interval: Duration,
    next_due: Instant,
    last_seq: u32,
}

impl Pace {
    fn new(rate_hz: f32) -> Self {
        Self {
            interval: interval(rate_hz),
            next_due: Instant::now(),
            last_seq: 0,
        }
    }

    fn sent(&mut self, seq: u32, now: Instant) {
        self.last_seq = seq;
        self.next_due = now + self.interval;
    }
}

/// The period of `rate_hz`, at most an hour (0, a negative or a non-finite rate: an hour). Never
/// panics: the decoder bounds rates, but the session must not trust that.
fn interval(rate_hz: f32) -> Duration {
    let hour = Duration::from_hours(1);
    if rate_hz.is_finite() && rate_hz > 0.0 {
        Duration::try_from_secs_f32(1.0 / rate_hz).map_or(hour, |d| d.min(hour))
    } else {
        hour
    }
}

struct Writer {
    sink: SplitSink<WebSocket, Message>,
    channels: Arc<Channels>,
    limits: SessionLimits,
    stats: Arc<SessionStats>,
    requested: Requested,
    window: RateWindow,
}

/// Degradation state of the cloud stream.
struct Flow {
    budget: u32,
    rate_hz: f32,
    slow_in_a_row: u32,
    fast_in_a_row: u32,
    last_change: Instant,
}

impl Writer {
    async fn send(&mut self, bytes: Bytes) -> Result<Duration, String> {
        let started = Instant::now();
        let len = bytes.len() as u64;
        match tokio::time::timeout(
            self.limits.send_timeout,
            self.sink.send(Message::Binary(bytes)),
        )
        .await
        {
            Ok(Ok(())) => {
                self.stats.messages.fetch_add(1, Ordering::Relaxed);
                self.stats.bytes.fetch_add(len, Ordering::Relaxed);
                let now = Instant::now();
                self.window.record(now, len as usize);
                let achieved = self.window.bits_per_s(now) as u64;
                self.stats
                    .max_session_bits_per_s
                    .fetch_max(achieved, Ordering::Relaxed);
                Ok(started.elapsed())
            }
            Ok(Err(e)) => Err(format!("send failed: {e}")),
            Err(_) => {
                self.stats.stalled.fetch_add(1, Ordering::Relaxed);
                Err(format!(
                    "client stopped reading (a send blocked for {:.0} s)",
                    self.limits.send_timeout.as_secs_f32()
                ))
            }
        }
    }

    async fn send_message(&mut self, m: &ServerMessage) -> Result<Duration, String> {
        let f = frame(wall_clock_ns(), m);
        self.send(f.bytes).await
    }

    async fn close(&mut self, close: Close) {
        let frame = Message::Close(Some(CloseFrame {
            code: close.code,
            reason: close.reason.as_str().into(),
        }));
        let _ = tokio::time::timeout(Duration::from_secs(1), self.sink.send(frame)).await;
    }

    async fn run(
        mut self,
        mut settings: watch::Receiver<Requested>,
        mut close_rx: mpsc::Receiver<Close>,
    ) -> Result<String, String> {
        let channels = Arc::clone(&self.channels);
        let mut events = channels.events.subscribe();
        let mut cloud_rx = channels.cloud.clone();
        let mut state_rx = [
            channels.poses.clone(),
            channels.ellipsoids.clone(),
            channels.telemetry.clone(),
        ];
        let mut camera_rx = channels.camera.clone();
        // A client says what it can take first thing; give its hello a moment so the bridge's
        // hello and the snapshot already respect it (clients that never send one get the
        // defaults).
        if let Ok(Ok(())) = tokio::time::timeout(HELLO_WAIT, settings.changed()).await {
            self.requested = *settings.borrow_and_update();
        }
        let hello = ServerMessage::Hello(Hello {
            robot: channels.robot.clone(),
            bridge_version: env!("CARGO_PKG_VERSION").into(),
            point_budget: self.requested.point_budget,
            cloud_rate_hz: self.requested.cloud_rate_hz,
            camera_rate_hz: self.requested.camera_rate_hz,
        });
        self.send_message(&hello).await?;
        self.send(channels.twin.bytes.clone()).await?;

        let mut state_pace: [Pace; 3] =
            std::array::from_fn(|_| Pace::new(self.limits.state_rate_hz));
        let mut cloud_pace = Pace::new(self.requested.cloud_rate_hz);
        let mut camera_pace = Pace::new(self.requested.camera_rate_hz);
        let mut flow = Flow {
            budget: self.requested.point_budget,
            rate_hz: self.requested.cloud_rate_hz,
            slow_in_a_row: 0,
            fast_in_a_row: 0,
            last_change: Instant::now(),
        };
        loop {
            let now = Instant::now();
            // Latest-wins streams: send each one's newest value when it is due.
            let mut pending: Option<Instant> = None;
            let mut want = |due: Instant| {
                pending = Some(pending.map_or(due, |p: Instant| p.min(due)));
            };
            let mut state_waiting = [false; 3];
            for (i, rx) in state_rx.iter_mut().enumerate() {
                let latest: Option<Frame> = rx.borrow_and_update().clone();
                if let Some(f) = latest.filter(|f| f.seq != state_pace[i].last_seq) {
                    if now >= state_pace[i].next_due {
                        self.send(f.bytes).await?;
                        state_pace[i].sent(f.seq, Instant::now());
                    } else {
                        state_waiting[i] = true;
                        want(state_pace[i].next_due);
                    }
                }
            }
            let latest_cloud = cloud_rx.borrow_and_update().clone();
            let mut cloud_waiting = false;
            if let Some(c) = latest_cloud.filter(|c| c.seq != cloud_pace.last_seq) {
                if now >= cloud_pace.next_due {
                    // Sized to the cap: a cloud per period takes at most 80 % of it (the
                    // state streams and the camera share the rest).
                    let cap_points = (0.8 * self.limits.max_bits_per_s
                        / 8.0
                        / f64::from(flow.rate_hz.max(0.1))
                        / CLOUD_BYTES_PER_POINT) as u32;
                    let budget = flow.budget.min(cap_points.max(1));
                    let bytes = c.encode(budget as usize);
                    if !self
                        .window
                        .fits(Instant::now(), bytes.len(), self.limits.max_bits_per_s)
                    {
                        // Over the cap in this window: skip it, a newer cloud follows.
                        self.stats.clouds_over_cap.fetch_add(1, Ordering::Relaxed);
                        cloud_pace.sent(c.seq, Instant::now());
                        continue;
                    }
                    let took = self.send(bytes).await?;
                    self.stats.clouds.fetch_add(1, Ordering::Relaxed);
                    self.stats.points.fetch_add(
                        u64::from(budget).min(c.cloud.len() as u64),
                        Ordering::Relaxed,
                    );
                    cloud_pace.sent(c.seq, Instant::now());
                    if let Some(d) = self.adapt(&mut flow, took) {
                        cloud_pace.interval = interval(flow.rate_hz);
                        self.send_message(&ServerMessage::Degraded(d)).await?;
                    }
                } else {
                    cloud_waiting = true;
                    want(cloud_pace.next_due);
                }
            }
            let latest_camera = camera_rx.borrow_and_update().clone();
            let mut camera_waiting = false;
            if let Some(f) = latest_camera.filter(|f| f.seq != camera_pace.last_seq) {
                if self.requested.camera_rate_hz <= 0.0 {
                    camera_pace.last_seq = f.seq;
                } else if now >= camera_pace.next_due {
                    self.send(f.bytes).await?;
                    camera_pace.sent(f.seq, Instant::now());
                } else {
                    camera_waiting = true;
                    want(camera_pace.next_due);
                }
            }
            let wake = pending;
            let [poses_rx, ellipsoids_rx, telemetry_rx] = &mut state_rx;
            tokio::select! {
                biased;
                close = close_rx.recv() => {
                    let close = close.unwrap_or(Close { code: 1000, reason: "reader ended".into() });
                    let reason = close.reason.clone();
                    let normal = close.code == 1000;
                    self.close(close).await;
                    return if normal { Ok(reason) } else { Err(reason) };
                }
                ev = events.recv() => match ev {
                    Ok(f) => { self.send(f.bytes).await?; }
                    Err(broadcast::error::RecvError::Lagged(n)) => {
                        let m = ServerMessage::Notice(Notice {
                            level: NoticeLevel::Warning,
                            text: format!("{n} authority events were not delivered (client too slow)"),
                        });
                        self.send_message(&m).await?;
                    }
                    Err(broadcast::error::RecvError::Closed) => return Ok("bridge stopping".into()),
                },
                changed = settings.changed() => {
                    if changed.is_err() {
                        continue;
                    }
                    let r = *settings.borrow_and_update();
                    self.requested = r;
                    flow.budget = r.point_budget;
                    flow.rate_hz = r.cloud_rate_hz;
                    cloud_pace.interval = interval(r.cloud_rate_hz);
                    camera_pace.interval = interval(r.camera_rate_hz);
                }
                r = poses_rx.changed(), if !state_waiting[0] => { r.map_err(|_| "hub stopped".to_string())?; }
                r = ellipsoids_rx.changed(), if !state_waiting[1] => { r.map_err(|_| "hub stopped".to_string())?; }
                r = telemetry_rx.changed(), if !state_waiting[2] => { r.map_err(|_| "hub stopped".to_string())?; }
                r = cloud_rx.changed(), if !cloud_waiting => { r.map_err(|_| "hub stopped".to_string())?; }
                r = camera_rx.changed(), if !camera_waiting => { r.map_err(|_| "hub stopped".to_string())?; }
                () = sleep_until(wake), if wake.is_some() => {}
            }
        }
    }

    /// Lowers or restores the cloud budget and rate from how long the last cloud took to send.
    fn adapt(&self, flow: &mut Flow, took: Duration) -> Option<Degraded> {
        let period = interval(flow.rate_hz);
        if took > period / 2 {
            flow.slow_in_a_row += 1;
            flow.fast_in_a_row = 0;
        } else if took < period / 8 {
            flow.fast_in_a_row += 1;
            flow.slow_in_a_row = 0;
        }
        let min_budget = self
            .limits
            .min_point_budget
            .min(self.requested.point_budget);
        if flow.slow_in_a_row >= 2 {
            flow.slow_in_a_row = 0;
            flow.last_change = Instant::now();
            let reason = if flow.budget > min_budget {
                flow.budget = (flow.budget / 2).max(min_budget);
                "client is not keeping up: fewer points"
            } else if flow.rate_hz > self.limits.min_cloud_rate_hz {
                flow.rate_hz = (flow.rate_hz / 2.0).max(self.limits.min_cloud_rate_hz);
                "client is not keeping up: lower cloud rate"
            } else {
                return None;
            };
            self.stats.degraded.fetch_add(1, Ordering::Relaxed);
            return Some(Degraded {
                cloud_rate_hz: flow.rate_hz,
                point_budget: flow.budget,
                reason: reason.into(),
            });
        }
        let recovered = flow.fast_in_a_row >= 10
            && flow.last_change.elapsed() > Duration::from_secs(5)
            && (flow.rate_hz < self.requested.cloud_rate_hz
                || flow.budget < self.requested.point_budget);
        if recovered {
            flow.fast_in_a_row = 0;
            flow.last_change = Instant::now();
            if flow.rate_hz < self.requested.cloud_rate_hz {
                flow.rate_hz = (flow.rate_hz * 2.0).min(self.requested.cloud_rate_hz);
            } else {
                flow.budget = flow
                    .budget
                    .saturating_mul(2)
                    .min(self.requested.point_budget);
            }
            return Some(Degraded {
                cloud_rate_hz: flow.rate_hz,
                point_budget: flow.budget,
                reason: "client keeps up again: restoring".into(),
            });
        }
        None
    }
}

async fn sleep_until(wake: Option<Instant>) {
    if let Some(t) = wake {
        tokio::time::sleep_until(t).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_never_panic_and_stay_within_an_hour() {
        assert_eq!(interval(4.0), Duration::from_millis(250));
        for rate in [
            1e-25,
            f32::MIN_POSITIVE,
            0.0,
            -1.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ] {
            assert_eq!(interval(rate), Duration::from_hours(1), "{rate}");
        }
    }

    #[test]
    fn a_session_that_panics_still_leaves_the_open_count() {
        // Issue #15: a panic skipped the decrement, and 32 such sessions locked everyone out.
        let stats = Arc::new(SessionStats::default());
        let s = Arc::clone(&stats);
        let result = std::panic::catch_unwind(move || {
            let _open = OpenSession::new(s);
            panic!("a bug inside the session");
        });
        assert!(result.is_err());
        assert_eq!(stats.open.load(Ordering::Relaxed), 0);
    }
}
