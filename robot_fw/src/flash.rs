//! The board's flash: its identity, two table slots, and the receiving end
//! of the flash protocol of `shared_proto::link`.
//!
//! ```text
//! region: | slot A (slot_size) | slot B (slot_size) |        identity: | "RSID" | robot | team | requests | vertices | mission |
//! slot:   | "RSLT" | robot | seq | 0 | plan hash | len | table ... |
//! ```
//!
//! The table in force is the newest (by sequence number) slot that passes
//! the boot checks ([`check`]). A flash goes to the other slot: erased at
//! [`Flasher::begin`], written chunk by chunk, checked whole at
//! [`Flasher::end`] with the same [`check`] as at boot, and committed by
//! writing the slot's header, its magic last. Until that last write the
//! slot does not parse, so a transfer cut anywhere (a lost frame, a reset,
//! power) leaves the previous table in force. The slots are read in place,
//! as a microcontroller's memory-mapped flash is ([`MappedFlash`]); they are
//! written through `embedded-storage`'s [`NorFlash`], which can only clear
//! bits of an erased page.

use embedded_storage::nor_flash::NorFlash;
use shared_proto::link::{
    CHUNK_ALIGN, FlashError, FlashHeader, Identity, LINK_VERSION, MAX_CHUNK, SLOT_HEADER,
    SLOT_MAGIC, Slot, SlotState,
};
use shared_proto::table::{CRC, Header, StrategyTable, TableError};

/// Flash that reads in place: the whole region, as it is now.
pub trait MappedFlash: NorFlash {
    /// The region's bytes.
    fn bytes(&self) -> &[u8];
}

/// The magic of an identity block.
pub const IDENTITY_MAGIC: [u8; 4] = *b"RSID";

/// The size of an identity block.
pub const IDENTITY_LEN: usize = 4 + 1 + 1 + 2 + 2 + 8;

/// Whose tables a board takes: its robot, and the mission it belongs to
/// (the team's size and the city's, and the mission file's hash).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Owner {
    /// The robot index.
    pub robot: u8,
    /// The number of robots of the team.
    pub team: u8,
    /// The size of the mission's alphabet.
    pub requests: u16,
    /// The number of vertices of the city.
    pub vertices: u16,
    /// The hash of the mission file.
    pub mission: u64,
}

impl Owner {
    /// Parses an identity block; `None` when `bytes` holds none.
    pub fn parse(bytes: &[u8]) -> Option<Owner> {
        let b = bytes.get(..IDENTITY_LEN)?;
        if b[..4] != IDENTITY_MAGIC {
            return None;
        }
        let mut mission = [0u8; 8];
        mission.copy_from_slice(&b[10..18]);
        Some(Owner {
            robot: b[4],
            team: b[5],
            requests: u16::from_le_bytes([b[6], b[7]]),
            vertices: u16::from_le_bytes([b[8], b[9]]),
            mission: u64::from_le_bytes(mission),
        })
    }

    /// The identity block's bytes.
    pub fn to_bytes(&self) -> [u8; IDENTITY_LEN] {
        let mut b = [0u8; IDENTITY_LEN];
        b[..4].copy_from_slice(&IDENTITY_MAGIC);
        b[4] = self.robot;
        b[5] = self.team;
        b[6..8].copy_from_slice(&self.requests.to_le_bytes());
        b[8..10].copy_from_slice(&self.vertices.to_le_bytes());
        b[10..18].copy_from_slice(&self.mission.to_le_bytes());
        b
    }
}

/// The checks a table passes before a board runs it, at boot and at the
/// end of a flash alike: the table's own (magic, version, CRC, every
/// step), the plan hash it must have, and its owner: the robot, and, for a
/// provisioned board, the team's and the city's sizes.
///
/// # Errors
/// The first check that fails.
pub fn check<'t>(
    table: &'t [u8],
    plan: u64,
    robot: u8,
    owner: Option<&Owner>,
) -> Result<StrategyTable<'t>, TableError> {
    let t = StrategyTable::from_bytes(table)?;
    fits(&t, plan, robot, owner)?;
    Ok(t)
}

/// The checks of [`check`] past the table's own: its plan and its owner.
fn fits(
    t: &StrategyTable<'_>,
    plan: u64,
    robot: u8,
    owner: Option<&Owner>,
) -> Result<(), TableError> {
    t.check_owner(plan, robot)?;
    if let Some(o) = owner {
        let h = t.header();
        if h.team != o.team || h.requests != o.requests || h.vertices != o.vertices {
            return Err(TableError::BadHeader);
        }
    }
    Ok(())
}

/// A board's two slots over one flash region (slot A at 0, slot B at
/// `slot_size`), and its identity.
#[derive(Debug)]
pub struct Slots<F> {
    flash: F,
    slot_size: u32,
    owner: Option<Owner>,
}

/// The table in force.
#[derive(Clone, Copy, Debug)]
pub struct Active<'a> {
    /// Its slot (0 or 1).
    pub index: usize,
    /// Its slot's contents.
    pub slot: Slot<'a>,
    /// Its header.
    pub header: Header,
}

impl<F: MappedFlash> Slots<F> {
    /// The slots over `flash`, each `slot_size` bytes (a multiple of the
    /// flash's erase size; the region holds two), for `owner` (`None`: a
    /// board provisioned by its slot alone, which takes no flash).
    pub fn new(flash: F, slot_size: u32, owner: Option<Owner>) -> Self {
        Slots { flash, slot_size, owner }
    }

    /// The board's identity.
    pub fn owner(&self) -> Option<&Owner> {
        self.owner.as_ref()
    }

    /// The flash, to read or write it otherwise.
    pub fn flash(&self) -> &F {
        &self.flash
    }

    /// The largest table a slot holds.
    pub fn capacity(&self) -> u32 {
        self.slot_size.saturating_sub(SLOT_HEADER as u32)
    }

    fn region(&self, index: usize) -> &[u8] {
        let size = self.slot_size as usize;
        self.flash.bytes().get(index * size..(index + 1) * size).unwrap_or(&[])
    }

    /// Slot `index` as it parses (not yet checked).
    pub fn slot(&self, index: usize) -> Option<Slot<'_>> {
        Slot::parse(self.region(index))
    }

    /// Slot `index` checked as at boot: its table, or why it is refused.
    pub fn checked(&self, index: usize) -> Option<Result<Active<'_>, TableError>> {
        let slot = self.slot(index)?;
        let robot = self.owner.map_or(slot.robot, |o| o.robot);
        Some(check(slot.table, slot.mission, robot, self.owner.as_ref()).map(|t| Active {
            index,
            slot,
            header: *t.header(),
        }))
    }

    /// The table in force: the newest slot that passes the checks.
    pub fn active(&self) -> Option<Active<'_>> {
        let a = self.checked(0).and_then(Result::ok);
        let b = self.checked(1).and_then(Result::ok);
        match (a, b) {
            (Some(a), Some(b)) => {
                Some(if Slot::newer_than(b.slot.seq, a.slot.seq) { b } else { a })
            }
            (a, b) => a.or(b),
        }
    }

    /// What the board holds, as its identity says it.
    pub fn state(&self) -> SlotState {
        if let Some(a) = self.active() {
            return SlotState::Valid {
                plan: a.header.plan_hash,
                steps: a.header.steps,
                seq: a.slot.seq,
            };
        }
        let newest = [0, 1]
            .into_iter()
            .filter_map(|i| Some((self.slot(i)?.seq, self.checked(i)?)))
            .reduce(|x, y| if Slot::newer_than(y.0, x.0) { y } else { x });
        match newest {
            Some((_, Err(e))) => SlotState::Refused(e),
            _ => SlotState::Empty,
        }
    }

    /// The board's answer to `Who`.
    pub fn identity(&self, firmware: (u8, u8, u8)) -> Identity {
        Identity {
            link: LINK_VERSION,
            firmware,
            robot: self.owner.map(|o| o.robot).or_else(|| self.active().map(|a| a.header.robot)),
            mission: self.owner.map_or(0, |o| o.mission),
            slot: self.state(),
            capacity: self.capacity(),
        }
    }
}

/// A transfer under way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Transfer {
    index: usize,
    seq: u16,
    header: FlashHeader,
    next: u32,
}

/// The receiving end of the flash protocol: one transfer at a time, each
/// refusal ending it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Flasher {
    transfer: Option<Transfer>,
}

impl Flasher {
    /// Whether a transfer is under way.
    pub fn is_busy(&self) -> bool {
        self.transfer.is_some()
    }

    /// Forgets the transfer under way (the slot it was writing stays
    /// uncommitted).
    pub fn cancel(&mut self) {
        self.transfer = None;
    }

    /// A table of `h` follows: checks what the header tells (owner,
    /// mission, size) and erases the slot not in force. The next offset
    /// expected (0).
    ///
    /// # Errors
    /// Why the board does not take it.
    pub fn begin<F: MappedFlash>(
        &mut self,
        slots: &mut Slots<F>,
        h: FlashHeader,
    ) -> Result<u32, FlashError> {
        self.transfer = None;
        let Some(owner) = slots.owner else { return Err(FlashError::NotProvisioned) };
        if h.robot != owner.robot {
            return Err(FlashError::ForeignRobot { mine: owner.robot, sent: h.robot });
        }
        if h.mission != owner.mission {
            return Err(FlashError::ForeignMission { mine: owner.mission, sent: h.mission });
        }
        if h.len > slots.capacity() {
            return Err(FlashError::TooLarge { len: h.len, capacity: slots.capacity() });
        }
        let active = slots.active().map(|a| (a.index, a.slot.seq));
        let index = active.map_or(0, |(i, _)| 1 - i);
        // Newer than anything either slot holds, committed or not.
        let seq = [0, 1]
            .into_iter()
            .filter_map(|i| slots.slot(i).map(|s| s.seq))
            .reduce(|x, y| if Slot::newer_than(y, x) { y } else { x })
            .map_or(0, |s| s.wrapping_add(1));
        let from = index as u32 * slots.slot_size;
        slots.flash.erase(from, from + slots.slot_size).map_err(|_| FlashError::Storage)?;
        self.transfer = Some(Transfer { index, seq, header: h, next: 0 });
        Ok(0)
    }

    /// Table bytes at `offset`: written if they are the next ones; taken
    /// again without effect if they repeat bytes already written (a
    /// duplicated frame). The next offset expected.
    ///
    /// # Errors
    /// No transfer, a chunk out of order or malformed, a failed write:
    /// the transfer is over.
    pub fn chunk<F: MappedFlash>(
        &mut self,
        slots: &mut Slots<F>,
        offset: u32,
        data: &[u8],
    ) -> Result<u32, FlashError> {
        let t = self.transfer.take().ok_or(FlashError::NotBegun)?;
        let end = offset.checked_add(data.len() as u32).ok_or(FlashError::BadChunk)?;
        if data.len() > MAX_CHUNK || end > t.header.len || offset as usize % CHUNK_ALIGN != 0 {
            return Err(FlashError::BadChunk);
        }
        let base = t.index as u32 * slots.slot_size + SLOT_HEADER as u32;
        if end <= t.next && !data.is_empty() {
            // Already written: a duplicate if it is the same bytes.
            let at = (base + offset) as usize;
            if slots.flash.bytes().get(at..at + data.len()) == Some(data) {
                self.transfer = Some(t);
                return Ok(t.next);
            }
        }
        if offset != t.next {
            return Err(FlashError::OutOfOrder { expected: t.next, got: offset });
        }
        if data.len() % CHUNK_ALIGN != 0 && end != t.header.len {
            return Err(FlashError::BadChunk);
        }
        // Whole flash words: the last chunk padded with erased bytes.
        let mut word = [0xffu8; MAX_CHUNK + CHUNK_ALIGN];
        word[..data.len()].copy_from_slice(data);
        let n = data.len().next_multiple_of(CHUNK_ALIGN);
        slots.flash.write(base + offset, &word[..n]).map_err(|_| FlashError::Storage)?;
        self.transfer = Some(Transfer { next: end, ..t });
        Ok(end)
    }

    /// Every chunk is sent: checks the table written (the declared CRC,
    /// then [`check`] as at boot) and commits it. Its header.
    ///
    /// # Errors
    /// No transfer, missing bytes, a table that fails a check, a failed
    /// write. The table in force is then unchanged.
    pub fn end<F: MappedFlash>(
        &mut self,
        slots: &mut Slots<F>,
    ) -> Result<(Header, u16), FlashError> {
        let t = self.transfer.take().ok_or(FlashError::NotBegun)?;
        if t.next != t.header.len {
            return Err(FlashError::Incomplete { received: t.next, len: t.header.len });
        }
        let base = t.index * slots.slot_size as usize;
        let table = slots
            .flash
            .bytes()
            .get(base + SLOT_HEADER..base + SLOT_HEADER + t.header.len as usize)
            .ok_or(FlashError::Storage)?;
        let found = CRC.checksum(table);
        if found != t.header.crc {
            return Err(FlashError::TransferCrc { declared: t.header.crc, found });
        }
        // As at boot ([`check`]), with the plan told apart: the host declared it.
        let st = StrategyTable::from_bytes(table).map_err(FlashError::Table)?;
        let header = *st.header();
        if header.plan_hash != t.header.plan {
            return Err(FlashError::ForeignPlan {
                declared: t.header.plan,
                found: header.plan_hash,
            });
        }
        fits(&st, t.header.plan, t.header.robot, slots.owner.as_ref())
            .map_err(FlashError::Table)?;
        let slot = Slot { robot: t.header.robot, mission: t.header.plan, seq: t.seq, table };
        let bytes = slot.header().ok_or(FlashError::Storage)?;
        // The magic last: until it is written, the slot does not parse.
        let at = base as u32;
        slots.flash.write(at + 4, &bytes[4..]).map_err(|_| FlashError::Storage)?;
        slots.flash.write(at, &SLOT_MAGIC).map_err(|_| FlashError::Storage)?;
        match slots.active() {
            Some(a) if a.index == t.index => Ok((header, t.seq)),
            _ => Err(FlashError::Storage),
        }
    }
}

#[cfg(test)]
mod test {
    //! The protocol against a NOR flash in RAM that, like real NOR flash,
    //! only clears bits of erased pages, and that can lose power after
    //! any number of writes.
    use super::*;
    use embedded_storage::nor_flash::{ErrorType, NorFlashError, NorFlashErrorKind, ReadNorFlash};
    use shared_proto::table::{Interrupts, Primitive, Step, encode};

    const PAGE: usize = 1024;
    const SLOT: u32 = 8 * 1024;

    #[derive(Debug)]
    struct Nor {
        mem: Vec<u8>,
        /// Writes left before the power goes (`None`: never).
        power: Option<usize>,
    }

    #[derive(Debug)]
    struct NorError(NorFlashErrorKind);

    impl NorFlashError for NorError {
        fn kind(&self) -> NorFlashErrorKind {
            self.0
        }
    }

    impl ErrorType for Nor {
        type Error = NorError;
    }

    impl ReadNorFlash for Nor {
        const READ_SIZE: usize = 1;
        fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), NorError> {
            let at = offset as usize;
            bytes.copy_from_slice(&self.mem[at..at + bytes.len()]);
            Ok(())
        }
        fn capacity(&self) -> usize {
            self.mem.len()
        }
    }

    impl NorFlash for Nor {
        const WRITE_SIZE: usize = 4;
        const ERASE_SIZE: usize = PAGE;
        fn erase(&mut self, from: u32, to: u32) -> Result<(), NorError> {
            let (from, to) = (from as usize, to as usize);
            if from % PAGE != 0 || to % PAGE != 0 || to > self.mem.len() {
                return Err(NorError(NorFlashErrorKind::NotAligned));
            }
            self.mem[from..to].fill(0xff);
            Ok(())
        }
        fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), NorError> {
            let at = offset as usize;
            if at % 4 != 0 || bytes.len() % 4 != 0 || at + bytes.len() > self.mem.len() {
                return Err(NorError(NorFlashErrorKind::NotAligned));
            }
            if let Some(p) = self.power.as_mut() {
                if *p == 0 {
                    return Err(NorError(NorFlashErrorKind::Other));
                }
                *p -= 1;
            }
            for (m, b) in self.mem[at..at + bytes.len()].iter_mut().zip(bytes) {
                *m &= *b;
            }
            Ok(())
        }
    }

    impl MappedFlash for Nor {
        fn bytes(&self) -> &[u8] {
            &self.mem
        }
    }

    const OWNER: Owner = Owner { robot: 1, team: 2, requests: 3, vertices: 4, mission: 0xabc };

    fn table(plan: u64, robot: u8, steps: usize) -> Vec<u8> {
        let header = Header {
            plan_hash: plan,
            robot,
            team: 2,
            requests: 3,
            vertices: 4,
            steps: steps as u16,
        };
        let steps: Vec<Step> = (0..steps)
            .map(|k| Step {
                primitive: Primitive::FollowRoad,
                vertex: (k % 4) as u16,
                until: Interrupts::NONE,
                action: shared_proto::table::Action::None,
            })
            .collect();
        let mut buf = vec![0u8; 4096];
        encode(&header, &steps, &mut buf).unwrap().to_vec()
    }

    fn board() -> Slots<Nor> {
        Slots::new(Nor { mem: vec![0xff; 2 * SLOT as usize], power: None }, SLOT, Some(OWNER))
    }

    fn declare(t: &[u8], plan: u64) -> FlashHeader {
        FlashHeader { robot: 1, mission: 0xabc, plan, len: t.len() as u32, crc: CRC.checksum(t) }
    }

    /// A whole transfer, in chunks of `size`.
    fn flash(
        s: &mut Slots<Nor>,
        t: &[u8],
        plan: u64,
        size: usize,
    ) -> Result<(Header, u16), FlashError> {
        let mut f = Flasher::default();
        f.begin(s, declare(t, plan))?;
        for (k, c) in t.chunks(size).enumerate() {
            f.chunk(s, (k * size) as u32, c)?;
        }
        f.end(s)
    }

    #[test]
    fn a_flashed_table_is_in_force_and_the_next_goes_to_the_other_slot() {
        let mut s = board();
        assert_eq!(s.state(), SlotState::Empty);
        let t1 = table(11, 1, 40);
        let (h, seq) = flash(&mut s, &t1, 11, MAX_CHUNK).unwrap();
        assert_eq!((h.plan_hash, h.steps, seq), (11, 40, 0));
        let a = s.active().unwrap();
        assert_eq!((a.index, a.slot.table), (0, &t1[..]));
        let t2 = table(22, 1, 7);
        flash(&mut s, &t2, 22, 8).unwrap();
        let a = s.active().unwrap();
        assert_eq!((a.index, a.header.plan_hash, a.slot.seq), (1, 22, 1));
        // And back to slot A, newer still.
        flash(&mut s, &t1, 11, 32).unwrap();
        let a = s.active().unwrap();
        assert_eq!((a.index, a.header.plan_hash, a.slot.seq), (0, 11, 2));
        assert_eq!(s.identity((1, 2, 3)).slot, SlotState::Valid { plan: 11, steps: 40, seq: 2 });
    }

    #[test]
    fn foreign_oversized_and_lying_flashes_are_refused_before_or_after_the_bytes() {
        let mut s = board();
        let mut f = Flasher::default();
        let t = table(5, 1, 3);
        let h = declare(&t, 5);
        assert_eq!(
            f.begin(&mut s, FlashHeader { robot: 0, ..h }),
            Err(FlashError::ForeignRobot { mine: 1, sent: 0 })
        );
        assert_eq!(
            f.begin(&mut s, FlashHeader { mission: 9, ..h }),
            Err(FlashError::ForeignMission { mine: 0xabc, sent: 9 })
        );
        assert!(matches!(
            f.begin(&mut s, FlashHeader { len: SLOT, ..h }),
            Err(FlashError::TooLarge { .. })
        ));
        // A table of robot 0 declared as robot 1's; of another plan than
        // declared; of another city; a lying CRC.
        let other = table(5, 0, 3);
        assert_eq!(
            flash(&mut s, &other, 5, 16),
            Err(FlashError::Table(TableError::ForeignRobot { expected: 1, found: 0 }))
        );
        assert_eq!(
            flash(&mut s, &t, 6, 16),
            Err(FlashError::ForeignPlan { declared: 6, found: 5 })
        );
        let mut city = t.clone();
        city[18] = 9; // vertices
        let n = city.len();
        let crc = CRC.checksum(&city[..n - 4]).to_le_bytes();
        city[n - 4..].copy_from_slice(&crc);
        assert_eq!(flash(&mut s, &city, 5, 16), Err(FlashError::Table(TableError::BadHeader)));
        f.begin(&mut s, FlashHeader { crc: 1, ..h }).unwrap();
        f.chunk(&mut s, 0, &t).unwrap();
        assert!(matches!(f.end(&mut s), Err(FlashError::TransferCrc { declared: 1, .. })));
        assert_eq!(s.state(), SlotState::Empty, "nothing committed");
        // An unprovisioned board takes nothing.
        let mut bare =
            Slots::new(Nor { mem: vec![0xff; 2 * SLOT as usize], power: None }, SLOT, None);
        assert_eq!(flash(&mut bare, &t, 5, 16), Err(FlashError::NotProvisioned));
    }

    #[test]
    fn corrupt_truncated_duplicated_and_reordered_chunks() {
        let mut s = board();
        let good = table(1, 1, 30);
        flash(&mut s, &good, 1, 64).unwrap();
        let t = table(2, 1, 30);
        let h = declare(&t, 2);
        let mut f = Flasher::default();
        // Corrupt: one bit flipped in a chunk (the link's CRC would catch
        // it; the declared CRC catches it here).
        let mut bad = t.clone();
        bad[40] ^= 4;
        f.begin(&mut s, h).unwrap();
        for (k, c) in bad.chunks(32).enumerate() {
            f.chunk(&mut s, (k * 32) as u32, c).unwrap();
        }
        assert!(matches!(f.end(&mut s), Err(FlashError::TransferCrc { .. })));
        // Truncated: the end before the last chunk.
        f.begin(&mut s, h).unwrap();
        f.chunk(&mut s, 0, &t[..32]).unwrap();
        assert_eq!(f.end(&mut s), Err(FlashError::Incomplete { received: 32, len: h.len }));
        assert_eq!(
            f.chunk(&mut s, 32, &t[32..64]),
            Err(FlashError::NotBegun),
            "the transfer is over"
        );
        // Duplicated: a chunk sent twice is taken once.
        f.begin(&mut s, h).unwrap();
        assert_eq!(f.chunk(&mut s, 0, &t[..32]), Ok(32));
        assert_eq!(f.chunk(&mut s, 0, &t[..32]), Ok(32));
        // A chunk at a written offset with other bytes is refused.
        let mut other = t[..32].to_vec();
        other[0] ^= 1;
        assert_eq!(
            f.chunk(&mut s, 0, &other),
            Err(FlashError::OutOfOrder { expected: 32, got: 0 })
        );
        // Reordered: a chunk ahead of the next one ends the transfer.
        f.begin(&mut s, h).unwrap();
        f.chunk(&mut s, 0, &t[..32]).unwrap();
        assert_eq!(
            f.chunk(&mut s, 64, &t[64..96]),
            Err(FlashError::OutOfOrder { expected: 32, got: 64 })
        );
        // Unaligned, too long, past the end.
        f.begin(&mut s, h).unwrap();
        assert_eq!(f.chunk(&mut s, 0, &t[..30]), Err(FlashError::BadChunk));
        f.begin(&mut s, h).unwrap();
        assert_eq!(f.chunk(&mut s, 0, &[0; MAX_CHUNK + 4]), Err(FlashError::BadChunk));
        f.begin(&mut s, h).unwrap();
        assert_eq!(f.chunk(&mut s, h.len - 4, &[0; 8]), Err(FlashError::BadChunk));
        // Through all of it the first table stayed in force.
        assert_eq!(s.active().unwrap().header.plan_hash, 1);
        // And the whole transfer, with every chunk duplicated, works.
        f.begin(&mut s, h).unwrap();
        for (k, c) in t.chunks(32).enumerate() {
            f.chunk(&mut s, (k * 32) as u32, c).unwrap();
            f.chunk(&mut s, (k * 32) as u32, c).unwrap();
        }
        f.end(&mut s).unwrap();
        assert_eq!(s.active().unwrap().header.plan_hash, 2);
    }

    #[test]
    fn power_lost_after_any_write_leaves_the_old_table_or_the_new_one() {
        let t1 = table(1, 1, 20);
        let t2 = table(2, 1, 20);
        let writes = t2.len().div_ceil(16) + 2;
        for budget in 0..=writes {
            let mut s = board();
            flash(&mut s, &t1, 1, 16).unwrap();
            s.flash.power = Some(budget);
            let r = flash(&mut s, &t2, 2, 16);
            // Reset: the board boots from what the flash holds.
            let mem = core::mem::take(&mut s.flash.mem);
            let after = Slots::new(Nor { mem, power: None }, SLOT, Some(OWNER));
            let plan = after.active().map(|a| a.header.plan_hash);
            if r.is_ok() {
                assert_eq!(plan, Some(2), "budget {budget}");
            } else {
                assert_eq!(plan, Some(1), "budget {budget}: the previous table stays in force");
            }
        }
    }

    #[test]
    fn a_board_provisioned_by_its_slot_alone_runs_it_and_names_its_robot() {
        let t = table(3, 1, 5);
        let mut mem = vec![0xff; 2 * SLOT as usize];
        Slot { robot: 1, mission: 3, seq: 0, table: &t }.write(&mut mem).unwrap();
        let s = Slots::new(Nor { mem, power: None }, SLOT, None);
        assert_eq!(s.active().unwrap().header.plan_hash, 3);
        assert_eq!(s.identity((0, 1, 0)).robot, Some(1));
        // A slot whose table is not its robot's is refused, and said so.
        let mut mem = vec![0xff; 2 * SLOT as usize];
        Slot { robot: 0, mission: 3, seq: 0, table: &t }.write(&mut mem).unwrap();
        let s = Slots::new(Nor { mem, power: None }, SLOT, None);
        assert!(s.active().is_none());
        assert!(matches!(s.state(), SlotState::Refused(TableError::ForeignRobot { .. })));
    }

    /// One frame of a host that may be wrong in every way.
    #[derive(Clone, Debug)]
    enum Op {
        Begin,
        /// Chunk `k` of 32 bytes, one bit flipped if `flip`.
        Chunk {
            k: usize,
            flip: bool,
        },
        /// Any bytes anywhere.
        Raw {
            offset: u32,
            len: usize,
        },
        End,
        /// The board resets: the transfer under way is forgotten.
        Reset,
    }

    fn op() -> impl proptest::strategy::Strategy<Value = Op> {
        use proptest::prelude::*;
        prop_oneof![
            Just(Op::Begin),
            (0usize..8, any::<bool>()).prop_map(|(k, flip)| Op::Chunk { k, flip }),
            (0u32..400, 0usize..120).prop_map(|(offset, len)| Op::Raw { offset, len }),
            Just(Op::End),
            Just(Op::Reset),
        ]
    }

    proptest::proptest! {
        /// Whatever a host sends, in whatever order, the table in force is
        /// always the old one or the new one whole, and nothing panics.
        #[test]
        fn any_frames_leave_the_old_table_or_the_whole_new_one(ops in proptest::collection::vec(op(), 0..60)) {
            let mut s = board();
            let old = table(1, 1, 30);
            flash(&mut s, &old, 1, 32).unwrap();
            let new = table(2, 1, 30);
            let mut f = Flasher::default();
            for op in ops {
                let _ = match op {
                    Op::Begin => f.begin(&mut s, declare(&new, 2)),
                    Op::Chunk { k, flip } => {
                        let mut c = new.get(k * 32..(k * 32 + 32).min(new.len())).unwrap_or(&[]).to_vec();
                        if flip && !c.is_empty() {
                            c[0] ^= 1;
                        }
                        f.chunk(&mut s, (k * 32) as u32, &c)
                    }
                    Op::Raw { offset, len } => f.chunk(&mut s, offset, &vec![0x5a; len]),
                    Op::End => f.end(&mut s).map(|_| 0),
                    Op::Reset => {
                        f = Flasher::default();
                        Ok(0)
                    }
                };
                let a = s.active().expect("a table in force");
                let whole = (a.header.plan_hash == 1 && a.slot.table == &old[..])
                    || (a.header.plan_hash == 2 && a.slot.table == &new[..]);
                proptest::prop_assert!(whole, "{:?}", a.header);
            }
        }
    }

    #[test]
    fn identity_blocks_round_trip() {
        assert_eq!(Owner::parse(&OWNER.to_bytes()), Some(OWNER));
        assert_eq!(Owner::parse(&[0xff; IDENTITY_LEN]), None);
        assert_eq!(Owner::parse(&OWNER.to_bytes()[..IDENTITY_LEN - 1]), None);
    }
}
