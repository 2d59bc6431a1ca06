//! SDO transfers of the rig task: one at a time per drive, waited for through the
//! event loop.

use std::time::Duration;

use super::{Class, Core};
use crate::can::Frame;
use crate::canopen::pdo::SdoWrite;
use crate::canopen::sdo::{AbortCode, AbortOrigin, SdoAbort, SdoDone, SdoEvent};
use crate::rig::RigError;

impl Core {
    pub(super) async fn on_sdo(&mut self, i: usize, f: &Frame, now: Duration) {
        match self.axes[i].sdo.on_frame(f, now) {
            Some(SdoEvent::Send(frame)) => {
                if let Err(e) = self.send(frame, Class::Normal).await {
                    let _ = self.axes[i].sdo.abort(AbortCode::GENERAL);
                    self.axes[i].sdo_result = Some(Err(SdoAbort {
                        index: 0,
                        sub: 0,
                        code: AbortCode::GENERAL,
                        origin: AbortOrigin::Client,
                        send: None,
                    }));
                    self.log(format!(
                        "{}: SDO segment not sent: {e}",
                        self.axis(i).label()
                    ));
                }
            }
            Some(SdoEvent::Done(d)) => self.axes[i].sdo_result = Some(Ok(d)),
            Some(SdoEvent::Aborted(a)) => {
                if let Some(frame) = a.send
                    && !self.tripped
                {
                    let _ = self.send(frame, Class::Normal).await;
                }
                self.axes[i].sdo_result = Some(Err(a));
            }
            None => {}
        }
    }

    pub(super) async fn sdo(
        &mut self,
        i: usize,
        index: u16,
        sub: u8,
        data: Option<&[u8]>,
    ) -> Result<Vec<u8>, RigError> {
        self.sdo_as(i, index, sub, data, Class::Normal).await
    }

    /// An expedited SDO transfer whose request goes out as `class` (the goodbye disarms
    /// the drives' heartbeat consumers even after a trip).
    pub(super) async fn sdo_as(
        &mut self,
        i: usize,
        index: u16,
        sub: u8,
        data: Option<&[u8]>,
        class: Class,
    ) -> Result<Vec<u8>, RigError> {
        let now = self.now();
        let op = if data.is_some() { "download" } else { "upload" };
        let a = &mut self.axes[i];
        a.sdo_result = None;
        let started = match data {
            Some(d) => a.sdo.start_download(index, sub, d, now),
            None => a.sdo.start_upload(index, sub, now),
        };
        let frame = started.map_err(|e| {
            RigError::Refused(format!(
                "{}: SDO {op} 0x{index:04X}:{sub}: {e}",
                self.cfg.axes[i].label()
            ))
        })?;
        if let Err(e) = self.send(frame, class).await {
            let _ = self.axes[i].sdo.abort(AbortCode::GENERAL);
            return Err(e);
        }
        loop {
            if let Some(r) = self.axes[i].sdo_result.take() {
                let a = self.axis(i);
                return match r {
                    Ok(SdoDone::Uploaded(v)) => Ok(v),
                    Ok(SdoDone::Downloaded) => Ok(Vec::new()),
                    Err(ab)
                        if ab.origin == AbortOrigin::Client && ab.code == AbortCode::TIMEOUT =>
                    {
                        Err(RigError::Timeout {
                            what: format!("{}: SDO {op} 0x{index:04X}:{sub}", a.label()),
                            timeout_ms: u64::from(self.cfg.sdo_timeout_ms),
                        })
                    }
                    Err(ab) => Err(RigError::Sdo {
                        axis: a.name.clone(),
                        node: a.node.get(),
                        op,
                        index,
                        sub,
                        abort: ab.code,
                    }),
                };
            }
            self.step().await?;
        }
    }

    pub(super) async fn sdo_write(
        &mut self,
        i: usize,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<(), RigError> {
        self.sdo(i, index, sub, Some(data)).await.map(|_| ())
    }

    pub(super) async fn sdo_writes(
        &mut self,
        i: usize,
        writes: &[SdoWrite],
    ) -> Result<(), RigError> {
        for w in writes {
            self.sdo_write(i, w.index, w.sub, &w.data).await?;
        }
        Ok(())
    }
}
