//! [`EvdevPedal`]: a foot switch read from `/dev/input/eventN` regardless of window focus.

use std::path::{Path, PathBuf};

use super::PedalInput;

/// An evdev key device; any key of it (or the configured code) is the pedal.
pub struct EvdevPedal {
    path: PathBuf,
    device: evdev::Device,
    code: Option<u16>,
    pressed: bool,
    grabbed: bool,
}

impl EvdevPedal {
    /// Opens `path`, grabs it when `grab` (its presses then reach no other program), and reads
    /// key `code` (a Linux `KEY_*` code), or any key when `None`.
    pub fn open(path: &Path, code: Option<u16>, grab: bool) -> Result<Self, String> {
        let mut device = evdev::Device::open(path)
            .map_err(|e| format!("pedal device {}: {e}", path.display()))?;
        device
            .set_nonblocking(true)
            .map_err(|e| format!("pedal device {}: non-blocking: {e}", path.display()))?;
        if grab {
            device
                .grab()
                .map_err(|e| format!("pedal device {}: grab: {e}", path.display()))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            device,
            code,
            pressed: false,
            grabbed: grab,
        })
    }
}

impl PedalInput for EvdevPedal {
    fn describe(&self) -> String {
        format!(
            "{} ({}{})",
            self.path.display(),
            self.device.name().unwrap_or("unnamed"),
            if self.grabbed { ", grabbed" } else { "" }
        )
    }

    fn level(&mut self, _now_ns: i64) -> Result<bool, String> {
        match self.device.fetch_events() {
            Ok(events) => {
                for e in events {
                    if e.event_type() == evdev::EventType::KEY
                        && self.code.is_none_or(|c| c == e.code())
                    {
                        // 1 press, 2 autorepeat (still pressed), 0 release.
                        self.pressed = e.value() != 0;
                    }
                }
                Ok(self.pressed)
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(self.pressed),
            Err(e) => Err(format!("{}: {e}", self.path.display())),
        }
    }
}
