//! The hierarchy over t, t/2, … (§5.4): bones of a finer level grafted onto the improvement
//! joints of the coarser skeleton.

use super::structure::*;
use crate::reeb::CriticalKind;

impl Structure {
    /// Grafts the finer level's bones onto improvement joints (§5.4). Returns the number of
    /// bones grafted.
    pub(super) fn refine(
        &mut self,
        fine: &Level,
        fine_s: &Structure,
        adjacency: &(Vec<usize>, Vec<u32>),
    ) -> usize {
        let (offsets, nbrs) = adjacency;
        let g = &fine.graph;
        let maxima: Vec<u32> = g
            .nodes
            .iter()
            .filter(|n| n.kind == CriticalKind::Maximum)
            .map(|n| n.vertex)
            .collect();
        let mut grafted = 0;
        let joints_now = self.joints.len();
        for j in 0..joints_now {
            if !self.joints[j].improvement {
                continue;
            }
            let mut new_bones = Vec::new();
            for (fb, bone) in fine_s.bones.iter().enumerate() {
                // Only bones that end at a tip carry the missed detail (a finger); a bone
                // between two joints inside one joint area would only add a spurious loop.
                if !matches!(bone.to, NodeRef::Tip(_)) {
                    continue;
                }
                let [start, end] = bone.ends;
                // The far end must lie in the joint; the near end in it too, or in a bone
                // incident to it (a finer ADF often moves the branching point down into
                // the coarse bone).
                let near_ok = match self.owner[start as usize] {
                    Owner::Joint(o) => o == j,
                    Owner::Bone(cb) => {
                        self.bones[cb].from == NodeRef::Joint(j)
                            || self.bones[cb].to == NodeRef::Joint(j)
                    }
                };
                if self.owner[end as usize] != Owner::Joint(j) || !near_ok {
                    continue;
                }
                let area: Vec<u32> = (0..fine_s.owner.len() as u32)
                    .filter(|&v| {
                        fine_s.owner[v as usize] == Owner::Bone(fb)
                            && self.owner[v as usize] == Owner::Joint(j)
                    })
                    .collect();
                if area.is_empty() {
                    continue;
                }
                let id = self.bones.len();
                for &v in &area {
                    self.owner[v as usize] = Owner::Bone(id);
                }
                let to = match bone.to {
                    NodeRef::Tip(_) => {
                        self.tips.push(end);
                        NodeRef::Tip(self.tips.len() - 1)
                    }
                    NodeRef::Joint(_) => NodeRef::Joint(j),
                };
                self.bones.push(Bone {
                    from: NodeRef::Joint(j),
                    to,
                    ends: bone.ends,
                    level: bone.level,
                    arc: bone.arc,
                    top: Vec::new(),
                });
                new_bones.push((id, start, end, matches!(bone.to, NodeRef::Joint(_))));
                grafted += 1;
            }
            if new_bones.is_empty() {
                continue;
            }
            // Split the joint into its connected pieces.
            let rest = self.vertices_of(Owner::Joint(j));
            let mut piece = vec![usize::MAX; self.owner.len()];
            let mut pieces = 0usize;
            for &seed in &rest {
                if piece[seed as usize] != usize::MAX {
                    continue;
                }
                let id = if pieces == 0 {
                    j
                } else {
                    self.joints.len() + pieces - 1
                };
                let mut stack = vec![seed];
                piece[seed as usize] = id;
                while let Some(v) = stack.pop() {
                    for &u in &nbrs[offsets[v as usize]..offsets[v as usize + 1]] {
                        if piece[u as usize] == usize::MAX
                            && self.owner[u as usize] == Owner::Joint(j)
                        {
                            piece[u as usize] = id;
                            stack.push(u);
                        }
                    }
                }
                pieces += 1;
            }
            for _ in 1..pieces {
                self.joints.push(Joint { improvement: false });
            }
            for &v in &rest {
                self.owner[v as usize] = Owner::Joint(piece[v as usize]);
            }
            // Improvement where a fine maximum is still inside a piece.
            self.joints[j].improvement = false;
            for &m in &maxima {
                if let Owner::Joint(p) = self.owner[m as usize]
                    && (p == j || p >= joints_now)
                {
                    self.joints[p].improvement = true;
                }
            }
            // Grafted bones attach to the pieces holding their end points.
            for &(id, start, end, to_joint) in &new_bones {
                if let Owner::Joint(p) = self.owner[start as usize] {
                    self.bones[id].from = NodeRef::Joint(p);
                }
                if to_joint && let Owner::Joint(p) = self.owner[end as usize] {
                    self.bones[id].to = NodeRef::Joint(p);
                }
            }
            // Older bones attach to the piece they touch most.
            if pieces > 1 {
                for b in 0..self.bones.len() {
                    if new_bones.iter().any(|nb| nb.0 == b) {
                        continue;
                    }
                    let touches = |s: &Structure| {
                        let mut count = std::collections::HashMap::<usize, usize>::new();
                        for v in 0..s.owner.len() {
                            if s.owner[v] != Owner::Bone(b) {
                                continue;
                            }
                            for &u in &nbrs[offsets[v]..offsets[v + 1]] {
                                if let Owner::Joint(p) = s.owner[u as usize]
                                    && (p == j || p >= joints_now)
                                {
                                    *count.entry(p).or_default() += 1;
                                }
                            }
                        }
                        count
                            .into_iter()
                            .max_by_key(|&(p, c)| (c, std::cmp::Reverse(p)))
                            .map(|x| x.0)
                    };
                    let best = touches(self);
                    if let Some(p) = best {
                        let bone = &mut self.bones[b];
                        if bone.from == NodeRef::Joint(j) {
                            bone.from = NodeRef::Joint(p);
                        }
                        if bone.to == NodeRef::Joint(j) {
                            bone.to = NodeRef::Joint(p);
                        }
                    }
                }
            }
        }
        grafted
    }
}
