// mpirl/reward/mpirl_reward.hpp
// MPIRL's combined reward (paper Eq. 4): R(s, a) = D(s, a) + lambda * P(s),
// or with potential-based shaping R = D(s, a) + lambda * (P(s') - P(s)), and
// the paper's ablations (discriminator only, proximity only). D's term may be
// taken as -log(1 - D) or as D's logit instead (ours, off by default).
#pragma once

#include <cmath>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/reward/multitask_discriminator.hpp"
#include "mpirl/reward/proximity_model.hpp"

namespace mpirl::reward {

enum class ProximityShaping {
    Additive,             ///< lambda * P(s) (the paper, Eq. 4)
    PotentialDifference,  ///< lambda * (P(s') - P(s)) (potential-based shaping)
};

/// How D enters MPIRL's reward (z the target-conditioned logit, D = sigmoid z).
enum class DiscriminatorTerm {
    Probability,      ///< D itself, in (0, 1): the paper's Eq. 4
    NegLogOneMinusD,  ///< -log(1 - D) = softplus(z) >= 0 (ours as an option; robot-learning's GAIL reward)
    Logit,            ///< z = log D - log(1 - D) (ours as an option; AIRL's form)
};

struct MpirlRewardOptions {
    double lambda_prox = 1.0;  ///< weight of the proximity term (paper's lambda_prox)
    ProximityShaping shaping = ProximityShaping::Additive;
    bool use_discriminator = true;  ///< false: the "proximity only" ablation
    bool use_proximity = true;      ///< false: the "discriminator only" ablation (lambda = 0)
    DiscriminatorTerm disc_term = DiscriminatorTerm::Probability;
};

/// A RewardModel over references to the target-task discriminator reward and
/// the proximity model; both must outlive it.
template <class Scalar = float>
class MpirlReward {
public:
    MpirlReward(TargetDiscriminatorReward<Scalar>& disc, ProximityModel<Scalar>& prox, MpirlRewardOptions options = {})
        : disc_(&disc), prox_(&prox), opt_(options) {
        if (!std::isfinite(opt_.lambda_prox) || opt_.lambda_prox < 0.0)
            throw InvalidArgument("MpirlRewardOptions: lambda_prox must be finite and >= 0");
        if (!opt_.use_discriminator && !opt_.use_proximity)
            throw InvalidArgument("MpirlRewardOptions: at least one of the two reward terms must be used");
    }

    const MpirlRewardOptions& options() const { return opt_; }

    /// The two terms separately (for logging and heat maps): D's term as
    /// disc_term makes it (D(s, a) by default) and the proximity term as it
    /// enters the reward (before lambda).
    struct Terms {
        Vector<Scalar> discriminator, proximity;
    };

    Terms terms(const TransitionBatch<Scalar>& b, Rng& rng) {
        Terms t;
        const Index n = b.size();
        if (!opt_.use_discriminator)
            t.discriminator = Vector<Scalar>::Zero(n);
        else if (opt_.disc_term == DiscriminatorTerm::Probability)
            t.discriminator = disc_->probability(b.obs, b.act, rng);
        else if (opt_.disc_term == DiscriminatorTerm::Logit)
            t.discriminator = disc_->logits(b.obs, b.act, rng);
        else
            t.discriminator = gail_reward(disc_->logits(b.obs, b.act, rng), GailRewardForm::NegLogOneMinusD);
        if (!opt_.use_proximity) {
            t.proximity = Vector<Scalar>::Zero(n);
        } else if (opt_.shaping == ProximityShaping::Additive) {
            t.proximity = prox_->score(b.obs);
        } else {
            check_shape(b.next_obs, b.obs.rows(), n, "MpirlReward: next observations");
            t.proximity = prox_->score(b.next_obs) - prox_->score(b.obs);
        }
        return t;
    }

    Vector<Scalar> label(const TransitionBatch<Scalar>& b, Rng& rng) {
        const Terms t = terms(b, rng);
        return t.discriminator + static_cast<Scalar>(opt_.use_proximity ? opt_.lambda_prox : 0.0) * t.proximity;
    }

private:
    TargetDiscriminatorReward<Scalar>* disc_;
    ProximityModel<Scalar>* prox_;
    MpirlRewardOptions opt_;
};

}  // namespace mpirl::reward
