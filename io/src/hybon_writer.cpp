// HybonWriter: payloads streamed into a temporary file (directly or through a background writer
// thread), then index + header, then the rename.
#include <fcntl.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>

#include "volstream/io/atomic_file.h"
#include "volstream/io/hybon_format.h"

namespace vs::io {

struct HybonWriter::Slot {
    uint64_t offset = 0;
    uint64_t size = 0;
    uint64_t written = 0;
    XXH3_state_t* hash = nullptr;
    ~Slot() {
        if (hash) XXH3_freeState(hash);
    }
};

/// The background writer: pwrites queued payloads in order and starts their writeback early
/// (sync_file_range), so the fsync of commit() finds little left to do instead of the whole store
/// waiting for it.
struct HybonWriter::Queue {
    static constexpr size_t kMaxQueuedBytes = size_t(8) << 20;
    static constexpr uint64_t kWritebackBytes = uint64_t(16) << 20;
    struct Item {
        uint64_t offset;
        std::vector<uint8_t> bytes;
    };
    std::mutex mutex;
    std::condition_variable changed;
    std::deque<Item> items;
    std::vector<std::vector<uint8_t>> spare;
    size_t queuedBytes = 0;
    bool stop = false, busy = false;
    Status error;
    std::thread thread;
    int syncFd = -1;  // a second descriptor of the temporary file, for sync_file_range
    uint64_t unsyncedFrom = 0, unsyncedTo = 0;

    void run(AtomicFileWriter* file) {
        std::unique_lock<std::mutex> lock(mutex);
        for (;;) {
            changed.wait(lock, [&] { return stop || !items.empty(); });
            if (items.empty()) return;
            Item item = std::move(items.front());
            items.pop_front();
            busy = true;
            const bool failed = !error.ok();
            lock.unlock();
            Status s = failed ? Status::Ok()
                              : file->writeAt(item.offset, item.bytes.data(), item.bytes.size());
            if (s.ok() && !failed) writeback(item.offset, item.bytes.size());
            lock.lock();
            if (!s.ok() && error.ok()) error = s;
            queuedBytes -= item.bytes.size();
            if (spare.size() < 8) spare.push_back(std::move(item.bytes));
            busy = false;
            changed.notify_all();
        }
    }
    void writeback(uint64_t offset, size_t n) {
        if (syncFd < 0) return;
        if (unsyncedTo != offset) unsyncedFrom = offset;  // not contiguous: start a new range
        unsyncedTo = offset + n;
        if (unsyncedTo - unsyncedFrom < kWritebackBytes) return;
        // Best effort: a failure here only means the commit's fsync does the work.
        (void)::sync_file_range(syncFd, static_cast<off_t>(unsyncedFrom),
                                static_cast<off_t>(unsyncedTo - unsyncedFrom),
                                SYNC_FILE_RANGE_WRITE);
        unsyncedFrom = unsyncedTo;
    }
};

Result<std::unique_ptr<HybonWriter>> HybonWriter::create(const std::string& path) {
    std::unique_ptr<HybonWriter> w(new HybonWriter());
    VS_ASSIGN_OR_RETURN(w->m_file, AtomicFileWriter::create(path));
    return w;
}

HybonWriter::~HybonWriter() {
    if (!m_queue) return;
    {
        std::lock_guard<std::mutex> lock(m_queue->mutex);
        m_queue->stop = true;
    }
    m_queue->changed.notify_all();
    m_queue->thread.join();
    if (m_queue->syncFd >= 0) ::close(m_queue->syncFd);
}

Result<uint64_t> HybonWriter::appendQueued(std::vector<uint8_t> bytes) {
    if (!m_queue) {
        m_queue = std::make_unique<Queue>();
        m_queue->syncFd = ::open(m_file->tempPath().c_str(), O_RDONLY | O_CLOEXEC);
        m_queue->thread = std::thread([q = m_queue.get(), f = m_file.get()] { q->run(f); });
    }
    Queue& q = *m_queue;
    const uint64_t at = m_end;
    const size_t n = bytes.size();
    {
        std::unique_lock<std::mutex> lock(q.mutex);
        q.changed.wait(lock,
                       [&] { return q.queuedBytes < Queue::kMaxQueuedBytes || !q.error.ok(); });
        VS_RETURN_IF_ERROR(q.error);
        q.queuedBytes += n;
        q.items.push_back({at, std::move(bytes)});
    }
    q.changed.notify_all();
    m_end += n;
    return at;
}

std::vector<uint8_t> HybonWriter::queueBuffer(size_t capacity) {
    std::vector<uint8_t> b;
    if (m_queue) {
        std::lock_guard<std::mutex> lock(m_queue->mutex);
        if (!m_queue->spare.empty()) {
            b = std::move(m_queue->spare.back());
            m_queue->spare.pop_back();
        }
    }
    b.reserve(capacity);
    return b;
}

Status HybonWriter::drain() {
    if (!m_queue) return Status::Ok();
    std::unique_lock<std::mutex> lock(m_queue->mutex);
    m_queue->changed.wait(lock, [&] { return m_queue->items.empty() && !m_queue->busy; });
    return m_queue->error;
}

uint64_t HybonWriter::reserve(uint64_t bytes) {
    auto slot = std::make_unique<Slot>();
    slot->offset = m_end;
    slot->size = bytes;
    slot->hash = XXH3_createState();
    VS_CHECK(slot->hash != nullptr);
    XXH3_64bits_reset(slot->hash);
    m_end += bytes;
    const uint64_t id = m_nextSlot++;
    m_slots.emplace(id, std::move(slot));
    return id;
}

Status HybonWriter::writeNext(uint64_t id, const void* data, size_t n) {
    auto it = m_slots.find(id);
    VS_CHECK(it != m_slots.end());
    Slot& s = *it->second;
    VS_CHECK_LE(s.written + n, s.size);
    VS_RETURN_IF_ERROR(m_file->writeAt(s.offset + s.written, data, n));
    XXH3_64bits_update(s.hash, data, n);
    s.written += n;
    return Status::Ok();
}

Result<std::pair<uint64_t, uint64_t>> HybonWriter::finishSlot(uint64_t id) {
    auto it = m_slots.find(id);
    VS_CHECK(it != m_slots.end());
    Slot& s = *it->second;
    VS_CHECK_EQ(s.written, s.size);
    std::pair<uint64_t, uint64_t> r{s.offset, XXH3_64bits_digest(s.hash)};
    m_slots.erase(it);
    return r;
}

Result<uint64_t> HybonWriter::append(const void* data, size_t n) {
    const uint64_t at = m_end;
    VS_RETURN_IF_ERROR(m_file->writeAt(at, data, n));
    m_end += n;
    return at;
}

Result<std::pair<AtomicFileWriter*, uint64_t>> HybonWriter::compact(
    std::vector<HybonRecord>& records) {
    VS_CHECK(m_slots.empty());
    VS_RETURN_IF_ERROR(drain());
    uint64_t live = 0;
    for (const HybonRecord& r : records)
        if (r.hasPayload()) live += r.storedBytes;
    if (live == payloadBytes()) return std::make_pair(m_file.get(), m_end);
    // Copy live payloads in file order into a fresh temporary file, through a bounded buffer.
    VS_ASSIGN_OR_RETURN(m_compacted, AtomicFileWriter::create(m_file->path()));
    const int fd = ::open(m_file->tempPath().c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return ioError(m_file->tempPath() +
                       ": cannot reopen for compaction: " + std::strerror(errno));
    std::vector<size_t> order;
    for (size_t i = 0; i < records.size(); ++i)
        if (records[i].hasPayload()) order.push_back(i);
    std::sort(order.begin(), order.end(),
              [&](size_t a, size_t b) { return records[a].offset < records[b].offset; });
    std::vector<uint8_t> buf;
    uint64_t at = kHybonHeaderBytes;
    Status status;
    for (size_t i : order) {
        HybonRecord& r = records[i];
        buf.resize(r.storedBytes);
        size_t done = 0;
        while (done < buf.size() && status.ok()) {
            const ssize_t got = ::pread(fd, buf.data() + done, buf.size() - done,
                                        static_cast<off_t>(r.offset + done));
            if (got <= 0) status = ioError(m_file->tempPath() + ": compaction read failed");
            done += got > 0 ? static_cast<size_t>(got) : 0;
        }
        if (status.ok()) status = m_compacted->writeAt(at, buf.data(), buf.size());
        if (!status.ok()) break;
        r.offset = at;
        at += r.storedBytes;
    }
    ::close(fd);
    VS_RETURN_IF_ERROR(status);
    return std::make_pair(m_compacted.get(), at);
}

Status HybonWriter::finish(HybonHeader header, std::vector<HybonRecord> records) {
    std::sort(records.begin(), records.end(), [](const HybonRecord& a, const HybonRecord& b) {
        return std::make_pair(a.level, a.nodeIndex) < std::make_pair(b.level, b.nodeIndex);
    });
    VS_ASSIGN_OR_RETURN(auto target, compact(records));
    auto [out, end] = target;
    header.recordCount = records.size();
    header.indexOffset = end;
    const size_t indexBytes = records.size() * sizeof(HybonRecord);
    header.indexChecksum = checksum64(records.data(), indexBytes);
    VS_RETURN_IF_ERROR(out->writeAt(end, records.data(), indexBytes));
    const std::vector<uint8_t> hb = encodeHybonHeader(header);
    VS_RETURN_IF_ERROR(out->writeAt(0, hb.data(), hb.size()));
    VS_RETURN_IF_ERROR(out->commit());
    m_finishedBytes = end + indexBytes;
    m_compacted.reset();
    m_file.reset();  // removes the uncompacted temporary, if any
    return Status::Ok();
}

Status HybonWriter::finishPart(uint32_t index, uint32_t parts, uint64_t buildId,
                               std::vector<HybonRecord>& records) {
    VS_ASSIGN_OR_RETURN(auto target, compact(records));
    auto [out, end] = target;
    const std::vector<uint8_t> hb = encodeHybonPartHeader(index, parts, buildId, end);
    VS_RETURN_IF_ERROR(out->writeAt(0, hb.data(), hb.size()));
    VS_RETURN_IF_ERROR(out->commit());
    m_finishedBytes = end;
    m_compacted.reset();
    m_file.reset();
    return Status::Ok();
}

}  // namespace vs::io
