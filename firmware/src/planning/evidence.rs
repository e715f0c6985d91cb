//! Evidence against what the sensors already confirmed (not in the paper, whose range
//! sensors never lie).
//!
//! Paper Section III-C lets every scan overwrite the map. Real range sensors miss echoes
//! (dark or grazing rock, bubbles under water) and see things that are not there (dust,
//! turbidity). A missed echo reads "clear to the maximum range" and would free a wall the
//! map had confirmed; a false echo would put rock in a confirmed-free passage. So once a
//! voxel is confirmed, a reading that contradicts it is counted instead of obeyed: the state
//! turns only when the net count of contradicting readings reaches a threshold, and readings
//! that agree with the state count back. Confirmed rock takes more clear readings to free than
//! confirmed free space takes echoes to fill: a wrongly free voxel can be flown into, a wrongly
//! occupied one only costs a detour.
//!
//! The map holds 2 bits per voxel, so the counts live in a small ledger of the disputed voxels
//! only ([`EVIDENCE_CAPACITY`] of them); when it is full the oldest dispute is dropped and
//! counted.

use heapless::Vec;

use super::voxel_state::VoxelState;

/// Disputed voxels the ledger tracks at once.
pub const EVIDENCE_CAPACITY: usize = 64;

/// Net echoes that turn a confirmed-free voxel into an obstacle.
pub const ECHOES_TO_OVERTURN_FREE: i8 = 2;

/// Net clear readings through a confirmed obstacle that turn it free.
pub const CLEARS_TO_OVERTURN_OBSTACLE: i8 = 3;

/// What one reading says of one voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// The ray passed through the voxel.
    Clear,
    /// The ray's echo came from the voxel.
    Echo,
}

impl Reading {
    const fn state(self) -> VoxelState {
        match self {
            Reading::Clear => VoxelState::ConfirmedFree,
            Reading::Echo => VoxelState::ConfirmedObstacle,
        }
    }
}

/// The running count of one disputed voxel: echoes minus clear readings since the first
/// contradiction of its confirmed state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Dispute {
    /// Linear map index of the voxel (the map holds at most 65,536 voxels).
    index: u16,
    /// Echoes minus clear readings: positive against a confirmed-free voxel, negative against a
    /// confirmed obstacle.
    net_echoes: i8,
}

/// Counters of the ledger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EvidenceStats {
    /// Readings that contradicted a confirmed voxel.
    pub contradictions: u32,
    /// Confirmed voxels whose state the evidence turned.
    pub overturned: u32,
    /// Disputes dropped (oldest first) because the ledger was full.
    pub dropped: u32,
}

/// The disputed voxels and their counts (see the module doc).
#[derive(Debug, Clone, Default)]
pub struct EvidenceLedger {
    disputes: Vec<Dispute, EVIDENCE_CAPACITY>,
    stats: EvidenceStats,
}

impl EvidenceLedger {
    /// Counters so far.
    pub fn stats(&self) -> EvidenceStats {
        self.stats
    }

    /// Voxels in dispute now.
    pub fn disputed(&self) -> usize {
        self.disputes.len()
    }

    /// Weighs `reading` of the voxel at map index `index`, believed `state`, and returns the
    /// state the voxel is to have. An unconfirmed voxel takes the reading's state at once.
    pub fn weigh(&mut self, index: usize, state: VoxelState, reading: Reading) -> VoxelState {
        let Ok(index) = u16::try_from(index) else {
            // Outside any map this firmware can hold: nothing to weigh against.
            return reading.state();
        };
        let position = self.disputes.iter().position(|d| d.index == index);
        let step: i8 = match reading {
            Reading::Echo => 1,
            Reading::Clear => -1,
        };
        let (threshold, against) = match state {
            VoxelState::Free | VoxelState::AssumedObstacle => {
                self.remove(position);
                return reading.state();
            }
            VoxelState::ConfirmedFree => (ECHOES_TO_OVERTURN_FREE, reading == Reading::Echo),
            VoxelState::ConfirmedObstacle => {
                (-CLEARS_TO_OVERTURN_OBSTACLE, reading == Reading::Clear)
            }
        };
        if !against {
            // Agreement counts back an open dispute, and closes it at zero.
            if let Some(d) = position.and_then(|p| self.disputes.get_mut(p)) {
                d.net_echoes = d.net_echoes.saturating_add(step);
                if d.net_echoes == 0 || d.net_echoes.signum() != threshold.signum() {
                    self.remove(position);
                }
            }
            return state;
        }
        self.stats.contradictions = self.stats.contradictions.saturating_add(1);
        let net = match position.and_then(|p| self.disputes.get_mut(p)) {
            Some(d) => {
                d.net_echoes = d.net_echoes.saturating_add(step);
                d.net_echoes
            }
            None => {
                if self.disputes.is_full() {
                    self.disputes.remove(0);
                    self.stats.dropped = self.stats.dropped.saturating_add(1);
                }
                // Room was made just above.
                let _ = self.disputes.push(Dispute {
                    index,
                    net_echoes: step,
                });
                step
            }
        };
        if (threshold > 0 && net >= threshold) || (threshold < 0 && net <= threshold) {
            self.remove(self.disputes.iter().position(|d| d.index == index));
            self.stats.overturned = self.stats.overturned.saturating_add(1);
            reading.state()
        } else {
            state
        }
    }

    /// Forgets the dispute of the voxel at `index` (its state was set by other evidence).
    pub fn forget(&mut self, index: usize) {
        if self.disputes.is_empty() {
            return;
        }
        let position = u16::try_from(index)
            .ok()
            .and_then(|index| self.disputes.iter().position(|d| d.index == index));
        self.remove(position);
    }

    fn remove(&mut self, position: Option<usize>) {
        if let Some(p) = position
            && p < self.disputes.len()
        {
            self.disputes.remove(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unconfirmed_voxel_takes_the_reading_at_once() {
        let mut ledger = EvidenceLedger::default();
        for state in [VoxelState::Free, VoxelState::AssumedObstacle] {
            assert_eq!(
                ledger.weigh(3, state, Reading::Echo),
                VoxelState::ConfirmedObstacle
            );
            assert_eq!(
                ledger.weigh(3, state, Reading::Clear),
                VoxelState::ConfirmedFree
            );
        }
        assert_eq!(ledger.disputed(), 0);
        assert_eq!(ledger.stats(), EvidenceStats::default());
    }

    #[test]
    fn confirmed_free_space_needs_two_net_echoes_to_fill() {
        let mut ledger = EvidenceLedger::default();
        let free = VoxelState::ConfirmedFree;
        assert_eq!(ledger.weigh(7, free, Reading::Echo), free);
        assert_eq!(ledger.disputed(), 1);
        // A clear reading cancels the echo and closes the dispute.
        assert_eq!(ledger.weigh(7, free, Reading::Clear), free);
        assert_eq!(ledger.disputed(), 0);
        assert_eq!(ledger.weigh(7, free, Reading::Echo), free);
        assert_eq!(
            ledger.weigh(7, free, Reading::Echo),
            VoxelState::ConfirmedObstacle
        );
        assert_eq!(ledger.disputed(), 0);
        let stats = ledger.stats();
        assert_eq!((stats.contradictions, stats.overturned), (3, 1));
    }

    #[test]
    fn confirmed_rock_needs_three_net_clear_readings_to_free() {
        let mut ledger = EvidenceLedger::default();
        let rock = VoxelState::ConfirmedObstacle;
        assert_eq!(ledger.weigh(9, rock, Reading::Clear), rock);
        assert_eq!(ledger.weigh(9, rock, Reading::Clear), rock);
        // An echo from the rock counts one back.
        assert_eq!(ledger.weigh(9, rock, Reading::Echo), rock);
        assert_eq!(ledger.weigh(9, rock, Reading::Clear), rock);
        assert_eq!(
            ledger.weigh(9, rock, Reading::Clear),
            VoxelState::ConfirmedFree
        );
        assert_eq!(ledger.disputed(), 0);
        assert_eq!(ledger.stats().overturned, 1);
    }

    #[test]
    fn agreement_alone_opens_no_dispute() {
        let mut ledger = EvidenceLedger::default();
        for _ in 0..10 {
            ledger.weigh(1, VoxelState::ConfirmedFree, Reading::Clear);
            ledger.weigh(2, VoxelState::ConfirmedObstacle, Reading::Echo);
        }
        assert_eq!(ledger.disputed(), 0);
        assert_eq!(ledger.stats().contradictions, 0);
    }

    #[test]
    fn a_full_ledger_drops_its_oldest_dispute_and_counts_it() {
        let mut ledger = EvidenceLedger::default();
        let free = VoxelState::ConfirmedFree;
        for index in 0..=EVIDENCE_CAPACITY {
            ledger.weigh(index, free, Reading::Echo);
        }
        assert_eq!(ledger.disputed(), EVIDENCE_CAPACITY);
        assert_eq!(ledger.stats().dropped, 1);
        // Voxel 0's echo was forgotten: one more echo is again only the first.
        assert_eq!(ledger.weigh(0, free, Reading::Echo), free);
        // Voxel 2's was kept: its second echo fills it.
        assert_eq!(
            ledger.weigh(2, free, Reading::Echo),
            VoxelState::ConfirmedObstacle
        );
    }

    #[test]
    fn forgetting_closes_a_dispute_and_indices_beyond_u16_are_not_tracked() {
        let mut ledger = EvidenceLedger::default();
        ledger.weigh(5, VoxelState::ConfirmedFree, Reading::Echo);
        ledger.forget(5);
        assert_eq!(ledger.disputed(), 0);
        assert_eq!(
            ledger.weigh(70_000, VoxelState::ConfirmedFree, Reading::Echo),
            VoxelState::ConfirmedObstacle
        );
        assert_eq!(ledger.disputed(), 0);
    }
}
