// The truth's rows read ahead in a thread of their own
// (src/evaluation/row_prefetch.h): every row once, in order, across the
// chunk sizes and the bound on the rows held; what the reading throws
// comes out of Next after the rows read before it; an object destroyed
// before its rows are taken stops its thread.
#include "../../src/evaluation/row_prefetch.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <stdexcept>

namespace feeler::evaluation::internal {
namespace {

TEST(RowPrefetch, EveryRowOnceInOrder) {
  // 0 rows, fewer than the first chunk, and more than the 32 chunks held at
  // once (the producer waits for room).
  for (const int64_t n :
       {int64_t{0}, int64_t{5}, int64_t{32}, int64_t{33}, int64_t{40000}}) {
    int64_t produced = 0;
    RowPrefetch<int64_t> rows([&produced, n](int64_t* row) {
      if (produced == n) return false;
      *row = produced++;
      return true;
    });
    int64_t expected = 0, row = -1;
    while (rows.Next(&row)) ASSERT_EQ(row, expected++) << "n " << n;
    EXPECT_EQ(expected, n);
    EXPECT_FALSE(rows.Next(&row));  // And stays at the end.
  }
}

TEST(RowPrefetch, AFailureAfterTheRowsBeforeIt) {
  RowPrefetch<int> rows([i = 0](int* row) mutable {
    if (i == 1000) throw std::runtime_error("bad row");
    *row = i++;
    return true;
  });
  int row = -1, taken = 0;
  try {
    while (rows.Next(&row)) ASSERT_EQ(row, taken++);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "bad row");
  }
  EXPECT_EQ(taken, 1000);
  EXPECT_FALSE(rows.Next(&row));
}

TEST(RowPrefetch, DestroyedWhileTheReadingWaits) {
  // An endless source: the thread fills the rows it may hold and waits;
  // the destructor must end it (the test would hang otherwise).
  std::atomic<int64_t> produced{0};
  {
    RowPrefetch<int64_t> rows([&produced](int64_t* row) {
      *row = produced++;
      return true;
    });
    int64_t row = -1;
    ASSERT_TRUE(rows.Next(&row));
    EXPECT_EQ(row, 0);
  }
  // At most the held chunks, the one being filled and the one taken.
  EXPECT_LE(produced.load(), 34 * 512);
}

}  // namespace
}  // namespace feeler::evaluation::internal
