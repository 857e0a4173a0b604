//! The audible cue on every authority change (paper §III-C: the operator must never be surprised).
//! The cue *event* is always in the events log; a sound plays only with the `audio` feature
//! (rodio on the system's default output: it needs ALSA's development files to build on Linux),
//! and a machine without an output device gets a logged error, never a panic.

/// A two-tone pattern per direction: falling for guidance off (teleop), rising for guidance on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cue {
    /// α → 1.
    GuidanceOff,
    /// α → ½.
    GuidanceOn,
}

impl Cue {
    /// The cue for a change to `alpha`.
    pub fn for_alpha(alpha: f64) -> Self {
        if alpha >= 1.0 {
            Self::GuidanceOff
        } else {
            Self::GuidanceOn
        }
    }

    /// Its name in the events log.
    pub fn label(self) -> &'static str {
        match self {
            Self::GuidanceOff => "teleop (guidance off)",
            Self::GuidanceOn => "assist (guidance on)",
        }
    }

    /// The two tones (Hz), in order.
    pub fn tones_hz(self) -> [f32; 2] {
        match self {
            Self::GuidanceOff => [880.0, 440.0],
            Self::GuidanceOn => [440.0, 880.0],
        }
    }
}

/// Something that can sound a cue.
pub trait CuePlayer: Send {
    /// Starts the cue and returns at once.
    fn play(&mut self, cue: Cue);
}

/// The default output device (`audio` feature).
#[cfg(feature = "audio")]
pub struct AudioCue {
    sink: rodio::MixerDeviceSink,
}

#[cfg(feature = "audio")]
impl AudioCue {
    /// Opens the default output device.
    pub fn open() -> Result<Self, String> {
        rodio::DeviceSinkBuilder::open_default_sink()
            .map(|sink| Self { sink })
            .map_err(|e| format!("audio output for the authority cue: {e}"))
    }
}

#[cfg(feature = "audio")]
impl CuePlayer for AudioCue {
    fn play(&mut self, cue: Cue) {
        use rodio::Source as _;
        use std::time::Duration;
        let [a, b] = cue.tones_hz();
        let tone = |hz| {
            rodio::source::SineWave::new(hz)
                .take_duration(Duration::from_millis(120))
                .amplify(0.25)
        };
        self.sink
            .mixer()
            .add(tone(a).mix(tone(b).delay(Duration::from_millis(130))));
    }
}

/// The player this build has: the default output with `audio`, else none.
pub fn default_player() -> Option<Box<dyn CuePlayer>> {
    #[cfg(feature = "audio")]
    {
        match AudioCue::open() {
            Ok(p) => return Some(Box::new(p)),
            Err(e) => tracing::error!("{e}; cues are logged only"),
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_directions_sound_different() {
        assert_eq!(Cue::for_alpha(1.0), Cue::GuidanceOff);
        assert_eq!(Cue::for_alpha(0.5), Cue::GuidanceOn);
        let (off, on) = (Cue::GuidanceOff.tones_hz(), Cue::GuidanceOn.tones_hz());
        assert!(off[0] > off[1] && on[0] < on[1]);
    }
}
