// Recall counts every true contact frame of the log, decoded or not.
#include <gtest/gtest.h>

#include <unordered_map>

#include "feeler/evaluation/contact_evaluation.h"

namespace feeler::evaluation {
namespace {

TEST(ContactEvaluator, RecallCountsTrueContactsThatWereNeverDecoded) {
  // 100 truth rows, rows 40..59 in contact.
  std::unordered_map<int64_t, TruthAntennaRow> truth;
  for (int64_t i = 0; i < 100; ++i) {
    TruthAntennaRow r;
    r.contact = i >= 40 && i < 60;
    truth[i] = r;
  }
  ContactEvaluator e(truth, 0.004);
  // Only the first half of the log was decoded; every decoded contact found.
  for (int64_t i = 0; i < 50; ++i) {
    contact::FrameResult f;
    f.stamp_ns = i;
    f.in_contact = i >= 40;
    e.Add(f);
  }
  const ContactEvaluation r = e.Result();
  EXPECT_EQ(r.true_positive, 10);
  EXPECT_EQ(r.false_negative, 0);
  EXPECT_EQ(r.true_contact_frames, 20);
  EXPECT_EQ(r.missed_not_decoded, 10);
  // Over the decoded frames alone it would be 1.
  EXPECT_DOUBLE_EQ(r.recall, 0.5);
  EXPECT_DOUBLE_EQ(r.precision, 1.0);
}

}  // namespace
}  // namespace feeler::evaluation
