//! The discrete moves and which of them a network scores.

/// One discrete move of the UAV, in the world frame (x east, y north, z up).
///
/// The discriminants are the network's output indices and are part of the
/// policy-blob contract: append new moves, never reorder. The simulator
/// applies them (`world::Uav::apply`) and the runtime scores and shields
/// them; both use this one enum.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Action {
    /// One horizontal step towards +y.
    North = 0,
    /// One horizontal step towards -y.
    South = 1,
    /// One horizontal step towards -x.
    West = 2,
    /// One horizontal step towards +x.
    East = 3,
    /// One height level up (a no-op at the top level).
    Up = 4,
    /// One height level down (a no-op at the bottom level).
    Down = 5,
    /// Stay in place (the optional seventh action, off in the paper presets).
    Hold = 6,
}

impl Action {
    /// All actions in index order.
    pub const ALL: [Action; 7] = [
        Action::North,
        Action::South,
        Action::West,
        Action::East,
        Action::Up,
        Action::Down,
        Action::Hold,
    ];

    /// The action with network output index `idx`, if there is one.
    pub fn from_index(idx: usize) -> Option<Action> {
        Action::ALL.get(idx).copied()
    }

    /// This action's network output index.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as used in logs and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Action::North => "north",
            Action::South => "south",
            Action::West => "west",
            Action::East => "east",
            Action::Up => "up",
            Action::Down => "down",
            Action::Hold => "hold",
        }
    }

    /// Horizontal unit direction `(dx, dy)`; zero for vertical moves and hold.
    ///
    /// Integers, so that the world (`f64`) and the runtime (`f32`) each
    /// convert exactly into their own float type.
    pub fn horizontal(self) -> (i8, i8) {
        match self {
            Action::North => (0, 1),
            Action::South => (0, -1),
            Action::West => (-1, 0),
            Action::East => (1, 0),
            Action::Up | Action::Down | Action::Hold => (0, 0),
        }
    }

    /// Height-level change: +1, -1 or 0.
    pub fn level_delta(self) -> i32 {
        match self {
            Action::Up => 1,
            Action::Down => -1,
            _ => 0,
        }
    }
}

/// Which actions a network scores: always a prefix of [`Action::ALL`].
///
/// Stored in the blob header as one byte (its position here): append, never
/// insert.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ActionSet {
    /// The paper's six moves, north to down.
    Paper = 0,
    /// The six moves plus `hold`.
    WithHold = 1,
}

impl ActionSet {
    /// The set stored as `byte` in a blob header, if it is one we know.
    pub fn from_wire(byte: u8) -> Option<ActionSet> {
        match byte {
            0 => Some(ActionSet::Paper),
            1 => Some(ActionSet::WithHold),
            _ => None,
        }
    }

    /// The byte that stands for this set in a blob header.
    pub fn to_wire(self) -> u8 {
        self as u8
    }

    /// Number of actions, which is the width of the network's last layer.
    pub fn len(self) -> usize {
        match self {
            ActionSet::Paper => 6,
            ActionSet::WithHold => 7,
        }
    }

    /// Always false: every set has at least one action (clippy wants the pair).
    pub fn is_empty(self) -> bool {
        false
    }

    /// The set a vehicle flies: with `hold` exactly when it offers it.
    pub fn for_vehicle(hold_enabled: bool) -> ActionSet {
        if hold_enabled {
            ActionSet::WithHold
        } else {
            ActionSet::Paper
        }
    }

    /// The actions of this set, in index order.
    pub fn actions(self) -> &'static [Action] {
        &Action::ALL[..self.len()]
    }

    /// Short name, as printed by `tfdqn inspect`.
    pub fn name(self) -> &'static str {
        match self {
            ActionSet::Paper => "paper-6",
            ActionSet::WithHold => "with-hold-7",
        }
    }
}

/// A set of action indices, one bit per action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct ActionMask(u8);

impl ActionMask {
    /// No action allowed.
    pub const NONE: ActionMask = ActionMask(0);

    /// The first `n` actions (capped at the number of actions there are).
    pub fn first(n: usize) -> ActionMask {
        let n = n.min(Action::ALL.len());
        ActionMask(((1u16 << n) - 1) as u8)
    }

    /// Every action of `set`.
    pub fn of_set(set: ActionSet) -> ActionMask {
        ActionMask::first(set.len())
    }

    /// Whether action `idx` is in the mask.
    pub fn contains(self, idx: usize) -> bool {
        idx < 8 && self.0 & (1 << idx) != 0
    }

    /// This mask with `action` added.
    pub fn with(self, action: Action) -> ActionMask {
        ActionMask(self.0 | (1 << action.index()))
    }

    /// This mask with `action` removed.
    pub fn without(self, action: Action) -> ActionMask {
        ActionMask(self.0 & !(1 << action.index()))
    }

    /// Actions in both masks.
    pub fn intersect(self, other: ActionMask) -> ActionMask {
        ActionMask(self.0 & other.0)
    }

    /// Whether no action is allowed.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Number of actions in the mask.
    pub fn count(self) -> u32 {
        self.0.count_ones()
    }

    /// The mask whose bits are `bits` (bits past the last action dropped):
    /// the inverse of [`ActionMask::bits`].
    pub fn from_bits(bits: u8) -> ActionMask {
        ActionMask(bits & ActionMask::first(Action::ALL.len()).0)
    }

    /// The raw bits, bit `i` for action index `i`.
    pub fn bits(self) -> u8 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_round_trip() {
        for (idx, action) in Action::ALL.iter().enumerate() {
            assert_eq!(action.index(), idx);
            assert_eq!(Action::from_index(idx), Some(*action));
        }
        assert_eq!(Action::from_index(7), None);
        assert_eq!(ActionSet::Paper.actions().last(), Some(&Action::Down));
        assert_eq!(ActionSet::WithHold.actions().last(), Some(&Action::Hold));
        assert_eq!(ActionSet::for_vehicle(true), ActionSet::WithHold);
        assert_eq!(ActionSet::for_vehicle(false), ActionSet::Paper);
    }

    #[test]
    fn action_set_wire_bytes_are_positions() {
        for set in [ActionSet::Paper, ActionSet::WithHold] {
            assert_eq!(ActionSet::from_wire(set.to_wire()), Some(set));
        }
        assert_eq!(ActionSet::Paper.to_wire(), 0);
        assert_eq!(ActionSet::WithHold.to_wire(), 1);
        assert_eq!(ActionSet::from_wire(2), None);
    }

    #[test]
    fn masks() {
        let m = ActionMask::of_set(ActionSet::Paper);
        assert_eq!(m.count(), 6);
        assert!(m.contains(5) && !m.contains(6) && !m.contains(200));
        let m = m.without(Action::Up);
        assert!(!m.contains(4));
        assert_eq!(m.with(Action::Up), ActionMask::of_set(ActionSet::Paper));
        assert!(ActionMask::first(0).is_empty());
        assert_eq!(ActionMask::first(99).count(), 7);
        assert_eq!(ActionMask::from_bits(m.bits()), m);
        assert_eq!(ActionMask::from_bits(0xff), ActionMask::first(7));
    }
}
