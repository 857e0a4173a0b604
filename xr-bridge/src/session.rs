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
//! - Clouds travel in the coding the client's hello prefers ([`CloudCoding`]); when a cloud
//!   holds more points than the client may get, a fresh head pose (its View messages) picks
//!   them ([`crate::view_decimation`]), else an even stride does. The budget is the least of the
//!   client's request, its degradation, the bandwidth cap and the link's measured rate, each
//!   turned into points by the bytes a point took in the last clouds sent.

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
    ClientMessage, CloudCoding, Degraded, Hello, Notice, NoticeLevel, ServerMessage, decode_client,
};
use crate::view_decimation::{self, HeadView};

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

/// Bytes a point is assumed to take before a cloud in that coding has been sent: coding 1's
/// exact size with colour, and a cautious guess for coding 2 (measured ≈ 1–2 on a scan).
fn initial_bytes_per_point(coding: CloudCoding) -> f64 {
    match coding {
        CloudCoding::Box16 => 8.0,
        CloudCoding::GridDelta => 3.0,
    }
}

/// Bytes of a cloud message before its points (80 in coding 1, 64 in coding 2).
const CLOUD_HEADER_BYTES: usize = 80;

/// A head pose steers decimation for this long after it arrives (its own stamp is the
/// client's clock, which the bridge does not trust).
pub const VIEW_TTL: Duration = Duration::from_secs(1);

/// A head pose farther than this from the world origin (m) is refused (a headset that lost
/// tracking), and the session decimates as if it had none until a sane one arrives.
pub const MAX_VIEW_DISTANCE_M: f64 = 1_000.0;

/// Why a well-formed head pose is not used, if it is not.
pub fn view_refusal(world_from_head: &nalgebra::Isometry3<f64>) -> Option<String> {
    let d = world_from_head.translation.vector.norm();
    (d > MAX_VIEW_DISTANCE_M).then(|| {
        format!("head {d:.0} m from the world origin (at most {MAX_VIEW_DISTANCE_M:.0} m)")
    })
}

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
    /// Head poses refused ([`view_refusal`]).
    pub views_refused: AtomicU64,
    /// Clouds whose points a head pose chose.
    pub clouds_by_view: AtomicU64,
    /// Bytes of cloud messages sent (with [`SessionStats::points`]: bytes per point).
    pub cloud_bytes: AtomicU64,
    /// Clouds sent in coding 2.
    pub compact_clouds: AtomicU64,
    /// The newest head pose any client sent (`world_from_head`; for the status page and tests).
    pub last_view: std::sync::Mutex<Option<nalgebra::Isometry3<f64>>>,
}

/// What the client asked for (its hello), capped by the limits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Requested {
    point_budget: u32,
    cloud_rate_hz: f32,
    camera_rate_hz: f32,
    coding: CloudCoding,
}

/// A client's latest usable head pose and when it arrived.
type LatestView = Option<(Instant, nalgebra::Isometry3<f64>)>;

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
        coding: CloudCoding::Box16,
    };
    let (settings_tx, settings_rx) = watch::channel(initial);
    let (view_tx, view_rx) = watch::channel::<LatestView>(None);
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
        (settings_tx, view_tx),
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
        view: view_rx,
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
    (settings, view): (watch::Sender<Requested>, watch::Sender<LatestView>),
    close: mpsc::Sender<Close>,
    stats: Arc<SessionStats>,
) {
    let mut refused_view_logged = false;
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
                        cloud_codings,
                    },
                )) => {
                    // The decoder refused codings this bridge does not speak, so the client's
                    // first is one it can send.
                    let coding = cloud_codings.first().copied().unwrap_or(CloudCoding::Box16);
                    tracing::info!(%peer, client = %name, point_budget, max_cloud_rate_hz, coding = coding.name(), "client hello");
                    settings.send_replace(Requested {
                        point_budget: point_budget.min(limits.max_point_budget),
                        cloud_rate_hz: max_cloud_rate_hz.min(limits.max_cloud_rate_hz),
                        camera_rate_hz: camera_rate_hz.min(limits.max_camera_rate_hz),
                        coding,
                    });
                }
                Ok((_, ClientMessage::View { world_from_head })) => {
                    // A head pose steers this client's decimation only; it never reaches the
                    // robot side.
                    stats.views.fetch_add(1, Ordering::Relaxed);
                    if let Some(why) = view_refusal(&world_from_head) {
                        stats.views_refused.fetch_add(1, Ordering::Relaxed);
                        if !refused_view_logged {
                            refused_view_logged = true;
                            tracing::warn!(%peer, %why, "head pose refused (logged once per session)");
                        }
                        view.send_replace(None);
                        continue;
                    }
                    view.send_replace(Some((Instant::now(), world_from_head)));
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

    /// `seq` was sent, the send decided at `decided` (before encoding and writing it): the
    /// next is due an interval after that. Counting from the end of the send instead lost a
    /// cloud every few (a 30 Hz source reached a 30 Hz client at 25 Hz when encoding and
    /// writing a cloud took 6 ms).
    fn sent(&mut self, seq: u32, decided: Instant) {
        self.last_seq = seq;
        self.next_due = decided + self.interval;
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
    view: watch::Receiver<LatestView>,
}

/// Degradation state of the cloud stream.
struct Flow {
    budget: u32,
    rate_hz: f32,
    slow_in_a_row: u32,
    fast_in_a_row: u32,
    last_change: Instant,
    /// What a point took in the last clouds (bytes, an average of the last few).
    bytes_per_point: f64,
    /// The link's rate as the socket's push-back measured it (bit/s); `None` while sends
    /// complete without waiting (the link is not what limits).
    link_bits_per_s: Option<f64>,
    last_link_raise: Instant,
    /// Whether the link's rate is what limits the budget now (announced on each change).
    link_limits: bool,
}

impl Flow {
    /// Points that fit `bits_per_s` at the cloud rate, 80 % of it for clouds.
    fn points_within(&self, bits_per_s: f64) -> u32 {
        (0.8 * bits_per_s / 8.0 / f64::from(self.rate_hz.max(0.1)) / self.bytes_per_point)
            .clamp(1.0, f64::from(u32::MAX)) as u32
    }

    /// Learns from one cloud sent: its bytes per point, and — when the send had to wait for
    /// the socket — the link's rate. A link estimate is raised by a quarter each second that
    /// sends stay fast, and dropped once above `cap_bits_per_s` (the cap rules again).
    fn observe(&mut self, bytes: usize, points: usize, took: Duration, cap_bits_per_s: f64) {
        if points > 0 {
            let measured = bytes.saturating_sub(CLOUD_HEADER_BYTES) as f64 / points as f64;
            self.bytes_per_point = 0.5 * self.bytes_per_point + 0.5 * measured.clamp(0.05, 16.0);
        }
        let period = interval(self.rate_hz);
        if took > period / 4 {
            let sample = bytes as f64 * 8.0 / took.as_secs_f64().max(1e-6);
            self.link_bits_per_s =
                Some(self.link_bits_per_s.map_or(sample, |l| 0.5 * (l + sample)));
            self.last_link_raise = Instant::now();
        } else if let Some(link) = self.link_bits_per_s
            && took < period / 8
            && self.last_link_raise.elapsed() >= Duration::from_secs(1)
        {
            self.last_link_raise = Instant::now();
            let raised = link * 1.25;
            self.link_bits_per_s = (raised < cap_bits_per_s).then_some(raised);
        }
    }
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
        self.send_message(&self.hello()).await?;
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
            bytes_per_point: initial_bytes_per_point(self.requested.coding),
            link_bits_per_s: None,
            last_link_raise: Instant::now(),
            link_limits: false,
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
                        state_pace[i].sent(f.seq, now);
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
                    // Sized to the cap and to the link: a cloud per period takes at most 80 %
                    // of either (the state streams and the camera share the rest).
                    let coding = self.requested.coding;
                    let budget = flow
                        .budget
                        .min(flow.points_within(self.limits.max_bits_per_s));
                    // The link's budget keeps the degradation's floor.
                    let floor = self
                        .limits
                        .min_point_budget
                        .min(self.requested.point_budget);
                    let by_link = flow
                        .link_bits_per_s
                        .map(|l| (l, flow.points_within(l).max(floor)));
                    let link_limits = by_link.is_some_and(|(_, b)| b < budget);
                    let budget = by_link.map_or(budget, |(_, b)| budget.min(b));
                    if link_limits != flow.link_limits {
                        flow.link_limits = link_limits;
                        let reason = match by_link {
                            Some((link, _)) if link_limits => format!(
                                "the link carries about {:.1} Mbit/s: fewer points",
                                link * 1e-6
                            ),
                            _ => "the link keeps up again: restoring".into(),
                        };
                        if link_limits {
                            self.stats.degraded.fetch_add(1, Ordering::Relaxed);
                        }
                        self.send_message(&ServerMessage::Degraded(Degraded {
                            cloud_rate_hz: flow.rate_hz,
                            point_budget: budget,
                            reason,
                        }))
                        .await?;
                    }
                    let budget = budget as usize;
                    let view = (*self.view.borrow())
                        .filter(|(at, _)| at.elapsed() <= VIEW_TTL)
                        .map(|(_, world_from_head)| world_from_head);
                    let (encoded, sent_points) = match view {
                        Some(world_from_head) if budget < c.len() => {
                            let head = HeadView::new(&world_from_head, &c.world_from_cloud);
                            let chosen = view_decimation::choose(&c.grid, budget, &head);
                            self.stats.clouds_by_view.fetch_add(1, Ordering::Relaxed);
                            let n = chosen.len();
                            (c.encode_chosen(coding, chosen).await, n)
                        }
                        _ => (c.encode(coding, budget).await, budget.min(c.len())),
                    };
                    let bytes = match encoded {
                        Ok(bytes) => bytes,
                        Err(why) => {
                            // A bug, not the client's doing: skip this cloud, keep the session.
                            tracing::error!(%why, "cloud not sent");
                            cloud_pace.sent(c.seq, now);
                            continue;
                        }
                    };
                    if !self
                        .window
                        .fits(Instant::now(), bytes.len(), self.limits.max_bits_per_s)
                    {
                        // Over the cap in this window: skip it, a newer cloud follows.
                        self.stats.clouds_over_cap.fetch_add(1, Ordering::Relaxed);
                        cloud_pace.sent(c.seq, now);
                        continue;
                    }
                    let len = bytes.len();
                    let took = self.send(bytes).await?;
                    flow.observe(len, sent_points, took, self.limits.max_bits_per_s);
                    self.stats.clouds.fetch_add(1, Ordering::Relaxed);
                    self.stats
                        .points
                        .fetch_add(sent_points as u64, Ordering::Relaxed);
                    self.stats
                        .cloud_bytes
                        .fetch_add(len as u64, Ordering::Relaxed);
                    if coding == CloudCoding::GridDelta {
                        self.stats.compact_clouds.fetch_add(1, Ordering::Relaxed);
                    }
                    cloud_pace.sent(c.seq, now);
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
                    camera_pace.sent(f.seq, now);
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
                    let new_coding = r.coding != self.requested.coding;
                    self.requested = r;
                    if new_coding {
                        // Announced before the first cloud in it.
                        flow.bytes_per_point = initial_bytes_per_point(r.coding);
                        self.send_message(&self.hello()).await?;
                    }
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

    /// The hello that says what this client gets.
    fn hello(&self) -> ServerMessage {
        ServerMessage::Hello(Hello {
            robot: self.channels.robot.clone(),
            bridge_version: env!("CARGO_PKG_VERSION").into(),
            point_budget: self.requested.point_budget,
            cloud_rate_hz: self.requested.cloud_rate_hz,
            camera_rate_hz: self.requested.camera_rate_hz,
            cloud_coding: self.requested.coding,
        })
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

    fn flow(coding: CloudCoding) -> Flow {
        Flow {
            budget: 100_000,
            rate_hz: 10.0,
            slow_in_a_row: 0,
            fast_in_a_row: 0,
            last_change: Instant::now(),
            bytes_per_point: initial_bytes_per_point(coding),
            link_bits_per_s: None,
            last_link_raise: Instant::now(),
            link_limits: false,
        }
    }

    #[test]
    fn the_budget_follows_the_bytes_a_point_took() {
        let mut f = flow(CloudCoding::GridDelta);
        // 40 Mbit/s at 10 Hz, 80 % for clouds: 400 kB a cloud; at the first guess of 3 B/pt …
        assert_eq!(f.points_within(40e6), 133_333);
        // … then clouds of 1.5 B/pt: the estimate moves halfway each time.
        for _ in 0..20 {
            f.observe(80 + 15_000, 10_000, Duration::from_millis(1), 40e6);
        }
        assert!(
            (f.bytes_per_point - 1.5).abs() < 1e-3,
            "{}",
            f.bytes_per_point
        );
        assert_eq!(f.points_within(40e6), 266_666);
        assert!(
            f.link_bits_per_s.is_none(),
            "quick sends do not measure the link"
        );
    }

    #[test]
    fn a_send_that_waits_measures_the_link_and_quick_ones_raise_it_to_the_cap() {
        let mut f = flow(CloudCoding::Box16);
        // 400 kB that took 80 ms (more than a quarter of the 100 ms period): 40 Mbit/s.
        f.observe(400_000, 50_000, Duration::from_millis(80), 100e6);
        assert_eq!(f.link_bits_per_s, Some(40e6));
        // A second, 200 ms: the estimate averages (40 + 16) / 2.
        f.observe(400_000, 50_000, Duration::from_millis(200), 100e6);
        assert_eq!(f.link_bits_per_s, Some(28e6));
        // Quick sends raise it by a quarter once a second …
        f.last_link_raise = Instant::now() - Duration::from_secs(2);
        f.observe(400_000, 50_000, Duration::from_millis(1), 100e6);
        assert_eq!(f.link_bits_per_s, Some(35e6));
        f.observe(400_000, 50_000, Duration::from_millis(1), 100e6);
        assert_eq!(f.link_bits_per_s, Some(35e6), "not twice within a second");
        // … and drop it once it passes the cap.
        for _ in 0..5 {
            f.last_link_raise = Instant::now() - Duration::from_secs(2);
            f.observe(400_000, 50_000, Duration::from_millis(1), 100e6);
        }
        assert_eq!(f.link_bits_per_s, None);
    }

    #[test]
    fn head_poses_far_from_the_world_are_refused_by_name() {
        let near = nalgebra::Isometry3::translation(3.0, -2.0, 1.6);
        assert_eq!(view_refusal(&near), None);
        let lost = nalgebra::Isometry3::translation(0.0, 2.0e4, 0.0);
        let why = view_refusal(&lost).expect("refused");
        assert!(why.contains("20000 m from the world origin"), "{why}");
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
