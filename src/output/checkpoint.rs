//! Checkpoints: the whole `SimState` in one file, written atomically, so a long run can resume
//! exactly where it stopped. Layout: magic, a JSON header (scalars and counters), then the raw
//! little-endian particle arrays in header order.

use super::atomic::write_atomic;
use crate::record::Totals;
use crate::stepper::{Outflow, Overflow, SimState};
use crate::world::inflow::InflowProgress;
use crate::world::particles::Particles;
use bytemuck::{Pod, cast_slice};
use glam::Vec4;
use serde::{Deserialize, Serialize};
use std::io;
use std::path::Path;

/// The version digit changes whenever a state struct's layout does (format 2: 32-byte
/// `ContactSlot`; format 3: the position residuals after the positions; format 4: the velocity
/// residuals after the velocities), so an old checkpoint is refused with a clear message, not
/// misread.
const MAGIC: &[u8; 8] = b"GFCKPT4\n";
/// The oldest format still read. Formats before a residual array resume with those residuals 0,
/// as every run of their version had them.
const OLDEST_FORMAT_READ: u8 = b'2';
/// The first formats with the position and with the velocity residuals.
const FORMAT_WITH_POSITION_RESIDUALS: u8 = b'3';
const FORMAT_WITH_VELOCITY_RESIDUALS: u8 = b'4';

#[derive(Serialize, Deserialize)]
struct Header {
    time: f64,
    step: u64,
    next_id: u32,
    particles: usize,
    contact_slots: usize,
    wall_slots: usize,
    inflow: Vec<InflowProgress>,
    inserted_mass: f64,
    inserted_count: u64,
    outflow: Outflow,
    overflow: Overflow,
    totals: Totals,
    /// Simulated times of the frames written so far, so outputs continue their series.
    frame_times: Vec<f64>,
    /// The last contact pass's figures, which an output written at the checkpoint's step
    /// reports (a resumed run that has reached its end writes its last row without a step).
    /// Absent from checkpoints before them: zero, as those resumed.
    #[serde(default)]
    max_overlap_ratio: f32,
    #[serde(default)]
    elastic_energy: f64,
}

/// What a resumed run needs besides the state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    pub totals: Totals,
    /// Times of the output frames written so far (frame k is `particles_k.vtp`).
    pub frame_times: Vec<f64>,
}

pub fn write(
    path: &Path,
    state: &SimState,
    contact_slots: usize,
    wall_slots: usize,
    progress: &Progress,
) -> io::Result<()> {
    let header = Header {
        time: state.time,
        step: state.step,
        next_id: state.next_id,
        particles: state.particles.len(),
        contact_slots,
        wall_slots,
        inflow: state.inflow.clone(),
        inserted_mass: state.inserted_mass,
        inserted_count: state.inserted_count,
        outflow: state.outflow.clone(),
        overflow: state.overflow,
        totals: progress.totals.clone(),
        frame_times: progress.frame_times.clone(),
        max_overlap_ratio: state.max_overlap_ratio,
        elastic_energy: state.elastic_energy,
    };
    let json = serde_json::to_vec(&header).map_err(io::Error::other)?;
    let p = &state.particles;
    let mut bytes = Vec::with_capacity(64 + json.len() + p.len() * (96 + 64 * contact_slots));
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&json);
    bytes.extend_from_slice(cast_slice(&p.position));
    bytes.extend_from_slice(cast_slice(&p.position_residual));
    bytes.extend_from_slice(cast_slice(&p.velocity));
    bytes.extend_from_slice(cast_slice(&p.velocity_residual));
    bytes.extend_from_slice(cast_slice(&p.angular_velocity));
    bytes.extend_from_slice(cast_slice(&p.force));
    bytes.extend_from_slice(cast_slice(&p.torque));
    bytes.extend_from_slice(cast_slice(&p.material));
    bytes.extend_from_slice(cast_slice(&p.id));
    bytes.extend_from_slice(cast_slice(&p.contacts));
    bytes.extend_from_slice(cast_slice(&p.wall_contacts));
    write_atomic(path, &bytes)
}

fn invalid(path: &Path, what: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("{}: {what}", path.display()))
}

fn take<T: Pod>(bytes: &mut &[u8], count: usize, path: &Path) -> io::Result<Vec<T>> {
    let n = count * size_of::<T>();
    if bytes.len() < n {
        return Err(invalid(path, "checkpoint is truncated"));
    }
    let (head, rest) = bytes.split_at(n);
    *bytes = rest;
    Ok(bytemuck::pod_collect_to_vec(head))
}

/// Reads a checkpoint; the slot counts must match the case it resumes.
pub fn read(path: &Path, contact_slots: usize, wall_slots: usize) -> io::Result<(SimState, Progress)> {
    let data = std::fs::read(path).map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
    if data.len() < 16 || data[..6] != MAGIC[..6] {
        return Err(invalid(path, "not a granflow checkpoint"));
    }
    let format = data[6];
    if !(OLDEST_FORMAT_READ..=MAGIC[6]).contains(&format) || data[7] != MAGIC[7] {
        return Err(invalid(
            path,
            &format!(
                "checkpoint format {} was written by another granflow version; this one reads formats {} to {}: rerun the case from its start",
                format as char, OLDEST_FORMAT_READ as char, MAGIC[6] as char
            ),
        ));
    }
    let json_len = u64::from_le_bytes(data[8..16].try_into().unwrap()) as usize;
    let mut rest = &data[16..];
    if rest.len() < json_len {
        return Err(invalid(path, "checkpoint is truncated"));
    }
    let header: Header =
        serde_json::from_slice(&rest[..json_len]).map_err(|e| invalid(path, &format!("bad header: {e}")))?;
    rest = &rest[json_len..];
    if header.contact_slots != contact_slots || header.wall_slots != wall_slots {
        return Err(invalid(
            path,
            "was written with other contact slot counts than the case now gives; resume with the same case",
        ));
    }
    let n = header.particles;
    let residuals = |since: u8, rest: &mut &[u8]| {
        if format >= since { take(rest, n, path) } else { Ok(vec![Vec4::ZERO; n]) }
    };
    let position = take(&mut rest, n, path)?;
    let position_residual = residuals(FORMAT_WITH_POSITION_RESIDUALS, &mut rest)?;
    let velocity = take(&mut rest, n, path)?;
    let velocity_residual = residuals(FORMAT_WITH_VELOCITY_RESIDUALS, &mut rest)?;
    let particles = Particles {
        position,
        position_residual,
        velocity,
        velocity_residual,
        angular_velocity: take(&mut rest, n, path)?,
        force: take(&mut rest, n, path)?,
        torque: take(&mut rest, n, path)?,
        material: take(&mut rest, n, path)?,
        id: take(&mut rest, n, path)?,
        contacts: take(&mut rest, n * contact_slots, path)?,
        wall_contacts: take(&mut rest, n * wall_slots, path)?,
    };
    if !rest.is_empty() {
        return Err(invalid(
            path,
            "checkpoint holds more data than its header describes; rerun the case from its start",
        ));
    }
    let state = SimState {
        time: header.time,
        step: header.step,
        particles,
        next_id: header.next_id,
        inflow: header.inflow,
        inserted_mass: header.inserted_mass,
        inserted_count: header.inserted_count,
        outflow: header.outflow,
        overflow: header.overflow,
        max_overlap_ratio: header.max_overlap_ratio,
        elastic_energy: header.elastic_energy,
    };
    Ok((state, Progress { totals: header.totals, frame_times: header.frame_times }))
}
