//! Collision model, clearance, certified segment checks and QP repair (in progress).
