//! `Response::goal_failures`: each goal's reason in its own two bits (docs/ipc.md, status 2).

use prophet_ipc::GoalFailureKind;

const KINDS: [Option<GoalFailureKind>; 4] = [
    None,
    Some(GoalFailureKind::Unreachable),
    Some(GoalFailureKind::InCollision),
    Some(GoalFailureKind::Invalid),
];

/// The documented encoding computed as a base-4 number (digit `i` is goal `i`'s code).
fn reference(codes: &[u32]) -> u32 {
    codes
        .iter()
        .take(16)
        .rev()
        .fold(0u64, |w, &c| w * 4 + c as u64) as u32
}

#[test]
fn every_goal_reads_back_the_reason_written_for_it_in_random_goal_sets() {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..2000 {
        let n = (next() % 20) as usize; // up to 19 goals: those beyond 16 are dropped
        let codes: Vec<u32> = (0..n).map(|_| (next() % 4) as u32).collect();
        let word = GoalFailureKind::word(codes.iter().map(|&c| KINDS[c as usize]));
        assert_eq!(word, reference(&codes), "{codes:?}");
        for (i, &c) in codes.iter().enumerate() {
            let expected = if i < 16 { KINDS[c as usize] } else { None };
            assert_eq!(
                GoalFailureKind::of(word, i),
                expected,
                "goal {i} of {codes:?}"
            );
        }
        for i in n..40 {
            assert_eq!(GoalFailureKind::of(word, i), None, "goal {i} beyond {n}");
        }
    }
}

#[test]
fn a_word_of_zero_gives_no_reason_for_any_goal() {
    for i in 0..32 {
        assert_eq!(GoalFailureKind::of(0, i), None);
    }
    assert_eq!(GoalFailureKind::word([]), 0);
}
