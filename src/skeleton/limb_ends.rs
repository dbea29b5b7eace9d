//! Limb ends as tips (beyond the paper, [`super::LimbEnds::Tip`]): an improvement joint that
//! is the upper end of a single bone becomes that bone's tip.

use super::structure::*;

impl Structure {
    /// Beyond the paper ([`super::LimbEnds::Tip`]): an improvement joint that is the upper end of
    /// exactly one bone is the top of a protrusion whose maxima (toes, a mane) lie within ε
    /// of each other — detail below the scale, not a branching. It becomes that bone's tip,
    /// at its highest vertex in the bone's level, and its area the end of the bone. Whether
    /// such a top holds one maximum or several depends on the pose; with this rule a limb end
    /// is a tip either way. Segments are unchanged (a one-bone joint is its bone's segment).
    pub(super) fn tip_limb_ends(&mut self, levels: &[Level]) {
        let mut j = 0;
        while j < self.joints.len() {
            let incident: Vec<usize> = (0..self.bones.len())
                .filter(|&b| {
                    self.bones[b].from == NodeRef::Joint(j) || self.bones[b].to == NodeRef::Joint(j)
                })
                .collect();
            let limb_end = self.joints[j].improvement
                && incident.len() == 1
                && self.bones[incident[0]].to == NodeRef::Joint(j)
                && self.bones[incident[0]].from != NodeRef::Joint(j);
            if !limb_end {
                j += 1;
                continue;
            }
            let b = incident[0];
            let values = &levels[self.bones[b].level.min(levels.len() - 1)].values;
            let area = self.vertices_of(Owner::Joint(j));
            let Some(&top) = area
                .iter()
                .max_by(|&&x, &&y| values[x as usize].total_cmp(&values[y as usize]))
            else {
                j += 1;
                continue;
            };
            for &v in &area {
                self.owner[v as usize] = Owner::Bone(b);
            }
            self.bones[b].top = area;
            self.tips.push(top);
            self.bones[b].to = NodeRef::Tip(self.tips.len() - 1);
            self.bones[b].ends[1] = top;
            self.remove_joint(j);
        }
    }
}
